//! The Bluetooth LE [`LampLink`] (feature `ble`): btleplug on the system's
//! Bluetooth stack (BlueZ over D-Bus on Linux). A lamp is found by its MAC
//! among the devices that advertise the lamp service
//! ([`vlp_lamp::protocol::SERVICE_UUID`]); each command is written with
//! response to the configuration characteristic, and the reply is the
//! next notification, or a read where the characteristic does not notify.

use std::pin::Pin;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use btleplug::api::{
    BDAddr, Central, CharPropFlags, Characteristic, Manager as _, Peripheral as _, ScanFilter, WriteType,
};
use btleplug::platform::{Adapter, Manager, Peripheral};
use futures::{Stream, StreamExt};
use uuid::Uuid;
use vlp_core::MacAddress;
use vlp_lamp::protocol::{CONFIG_CHARACTERISTIC_UUID, SERVICE_UUID};

use crate::lamp_link::LampLink;

type Notifications = Pin<Box<dyn Stream<Item = btleplug::api::ValueNotification> + Send>>;

/// Lamps over Bluetooth LE.
pub struct BleLink {
    runtime: tokio::runtime::Runtime,
    adapter: Adapter,
    timeout: Duration,
    connected: Option<(Peripheral, Characteristic, Option<Notifications>)>,
}

impl BleLink {
    /// Opens Bluetooth adapter `index` (0 is the first); `timeout` bounds
    /// each scan, connection and reply.
    pub fn open(index: usize, timeout: Duration) -> Result<Self> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .context("cannot start the Bluetooth runtime")?;
        let adapter = runtime.block_on(async {
            let manager = Manager::new()
                .await
                .context("no Bluetooth stack (on Linux: is bluetoothd running, and D-Bus reachable?)")?;
            let adapters = manager.adapters().await.context("cannot list Bluetooth adapters")?;
            let n = adapters.len();
            adapters
                .into_iter()
                .nth(index)
                .with_context(|| format!("no Bluetooth adapter {index} ({n} found)"))
        })?;
        Ok(Self {
            runtime,
            adapter,
            timeout,
            connected: None,
        })
    }
}

impl LampLink for BleLink {
    fn connect(&mut self, mac: [u8; 6]) -> Result<()> {
        let (adapter, timeout) = (&self.adapter, self.timeout);
        let found = self.runtime.block_on(async {
            let service = Uuid::from_bytes(SERVICE_UUID);
            adapter
                .start_scan(ScanFilter {
                    services: vec![service],
                })
                .await
                .context("cannot scan")?;
            let want = BDAddr::from(mac);
            let deadline = tokio::time::Instant::now() + timeout;
            let peripheral = loop {
                let mut hit = None;
                for p in adapter.peripherals().await.context("cannot list devices")? {
                    if p.address() == want {
                        hit = Some(p);
                        break;
                    }
                }
                if let Some(p) = hit {
                    break p;
                }
                if tokio::time::Instant::now() >= deadline {
                    let _ = adapter.stop_scan().await;
                    bail!("not seen advertising the lamp service within {timeout:?}");
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            };
            let _ = adapter.stop_scan().await;
            tokio::time::timeout(timeout, peripheral.connect())
                .await
                .context("connection timed out")?
                .context("cannot connect")?;
            tokio::time::timeout(timeout, peripheral.discover_services())
                .await
                .context("service discovery timed out")?
                .context("cannot discover its services")?;
            let uuid = Uuid::from_bytes(CONFIG_CHARACTERISTIC_UUID);
            let Some(ch) = peripheral.characteristics().into_iter().find(|c| c.uuid == uuid) else {
                let _ = peripheral.disconnect().await;
                bail!("it has no configuration characteristic {uuid}");
            };
            let notes = if ch.properties.contains(CharPropFlags::NOTIFY) {
                peripheral
                    .subscribe(&ch)
                    .await
                    .context("cannot subscribe to its replies")?;
                Some(peripheral.notifications().await.context("cannot take its replies")?)
            } else {
                None
            };
            Ok((peripheral, ch, notes))
        });
        let connected = found.with_context(|| format!("lamp {}", MacAddress(mac)))?;
        self.connected = Some(connected);
        Ok(())
    }

    fn exchange(&mut self, frame: &[u8]) -> Result<Vec<u8>> {
        let timeout = self.timeout;
        let Some((peripheral, ch, notes)) = &mut self.connected else {
            bail!("no lamp connected");
        };
        self.runtime.block_on(async {
            tokio::time::timeout(timeout, peripheral.write(ch, frame, WriteType::WithResponse))
                .await
                .context("the write timed out")?
                .context("the write failed")?;
            match notes {
                Some(stream) => loop {
                    let note = tokio::time::timeout(timeout, stream.next())
                        .await
                        .context("no reply in time")?
                        .context("the lamp stopped notifying")?;
                    if note.uuid == ch.uuid {
                        break Ok(note.value);
                    }
                },
                None => tokio::time::timeout(timeout, peripheral.read(ch))
                    .await
                    .context("the read timed out")?
                    .context("the read failed"),
            }
        })
    }

    fn disconnect(&mut self) -> Result<()> {
        match self.connected.take() {
            Some((peripheral, _, _)) => self
                .runtime
                .block_on(peripheral.disconnect())
                .context("cannot disconnect"),
            None => Ok(()),
        }
    }
}
