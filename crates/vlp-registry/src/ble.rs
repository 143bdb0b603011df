//! Lamps over Bluetooth LE (btleplug; BlueZ on Linux): a [`LampLink`] that
//! scans for a lamp's MAC advertising the lamp service, connects, writes
//! command frames to its configuration characteristic and takes its
//! replies (notified, or read back). Every step is bounded by a timeout.

use std::pin::Pin;
use std::time::Duration;

use btleplug::api::{
    BDAddr, Central as _, CharPropFlags, Characteristic, Manager as _, Peripheral as _, ScanFilter, WriteType,
};
use btleplug::platform::{Adapter, Manager, Peripheral};
use futures::{Stream, StreamExt};
use uuid::Uuid;
use vlp_core::MacAddress;
use vlp_lamp::protocol::{CONFIG_CHARACTERISTIC_UUID, SERVICE_UUID};

use crate::send::{LampLink, LinkError};

type Notifications = Pin<Box<dyn Stream<Item = btleplug::api::ValueNotification> + Send>>;

/// Lamps over Bluetooth LE.
pub struct BleLink {
    runtime: tokio::runtime::Runtime,
    adapter: Adapter,
    timeout: Duration,
    connected: Option<(Peripheral, Characteristic, Option<Notifications>)>,
}

/// `what` timed out after the link's timeout, or failed with btleplug's
/// reason.
async fn bounded<T>(
    timeout: Duration,
    what_timed_out: &'static str,
    what_failed: &str,
    step: impl Future<Output = btleplug::Result<T>>,
) -> Result<T, LinkError> {
    tokio::time::timeout(timeout, step)
        .await
        .map_err(|_| LinkError::Timeout(what_timed_out))?
        .map_err(|e| LinkError::transport(what_failed, e))
}

impl BleLink {
    /// Opens Bluetooth adapter `index` (0 is the first); `timeout` bounds
    /// each scan, connection and reply.
    pub fn open(index: usize, timeout: Duration) -> Result<Self, LinkError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .map_err(|e| LinkError::transport("cannot start the Bluetooth runtime", e))?;
        let adapter = runtime.block_on(async {
            let manager = Manager::new().await.map_err(|e| {
                LinkError::transport(
                    "no Bluetooth stack (on Linux: is bluetoothd running, and D-Bus reachable?)",
                    e,
                )
            })?;
            let adapters = manager
                .adapters()
                .await
                .map_err(|e| LinkError::transport("cannot list Bluetooth adapters", e))?;
            let n = adapters.len();
            adapters
                .into_iter()
                .nth(index)
                .ok_or_else(|| LinkError::transport(format!("no Bluetooth adapter {index}"), format!("{n} found")))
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
    fn connect(&mut self, mac: [u8; 6]) -> Result<(), LinkError> {
        let (adapter, timeout) = (&self.adapter, self.timeout);
        let found = self.runtime.block_on(async {
            let service = Uuid::from_bytes(SERVICE_UUID);
            adapter
                .start_scan(ScanFilter {
                    services: vec![service],
                })
                .await
                .map_err(|e| LinkError::transport("cannot scan", e))?;
            let want = BDAddr::from(mac);
            let deadline = tokio::time::Instant::now() + timeout;
            let peripheral = loop {
                let mut hit = None;
                let seen = adapter
                    .peripherals()
                    .await
                    .map_err(|e| LinkError::transport("cannot list devices", e))?;
                for p in seen {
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
                    return Err(LinkError::NotFound(timeout));
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            };
            let _ = adapter.stop_scan().await;
            bounded(timeout, "the connection", "cannot connect", peripheral.connect()).await?;
            bounded(
                timeout,
                "service discovery",
                "cannot discover its services",
                peripheral.discover_services(),
            )
            .await?;
            let uuid = Uuid::from_bytes(CONFIG_CHARACTERISTIC_UUID);
            let Some(ch) = peripheral.characteristics().into_iter().find(|c| c.uuid == uuid) else {
                let _ = peripheral.disconnect().await;
                return Err(LinkError::transport("it has no configuration characteristic", uuid));
            };
            let notes = if ch.properties.contains(CharPropFlags::NOTIFY) {
                peripheral
                    .subscribe(&ch)
                    .await
                    .map_err(|e| LinkError::transport("cannot subscribe to its replies", e))?;
                Some(
                    peripheral
                        .notifications()
                        .await
                        .map_err(|e| LinkError::transport("cannot take its replies", e))?,
                )
            } else {
                None
            };
            Ok((peripheral, ch, notes))
        });
        let connected = found.map_err(|e| LinkError::transport(format!("lamp {}", MacAddress(mac)), e))?;
        self.connected = Some(connected);
        Ok(())
    }

    fn exchange(&mut self, frame: &[u8]) -> Result<Vec<u8>, LinkError> {
        let timeout = self.timeout;
        let Some((peripheral, ch, notes)) = &mut self.connected else {
            return Err(LinkError::NotConnected);
        };
        self.runtime.block_on(async {
            bounded(
                timeout,
                "the write",
                "the write failed",
                peripheral.write(ch, frame, WriteType::WithResponse),
            )
            .await?;
            match notes {
                Some(stream) => loop {
                    let note = tokio::time::timeout(timeout, stream.next())
                        .await
                        .map_err(|_| LinkError::Timeout("the reply"))?
                        .ok_or_else(|| LinkError::transport("no reply", "the lamp stopped notifying"))?;
                    if note.uuid == ch.uuid {
                        break Ok(note.value);
                    }
                },
                None => bounded(timeout, "the read", "the read failed", peripheral.read(ch)).await,
            }
        })
    }

    fn disconnect(&mut self) -> Result<(), LinkError> {
        match self.connected.take() {
            Some((peripheral, _, _)) => self
                .runtime
                .block_on(peripheral.disconnect())
                .map_err(|e| LinkError::transport("cannot disconnect", e)),
            None => Ok(()),
        }
    }
}
