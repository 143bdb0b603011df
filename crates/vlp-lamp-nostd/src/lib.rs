//! A build check, not a library to use: this crate is `no_std` and brings
//! its own panic handler, as firmware does. If `vlp-lamp` (or anything it
//! ever depends on) linked the standard library, whose panic handler
//! would then clash with this one, building this crate fails (E0152). It
//! also calls the lamp's whole path once, so that none of it hides behind
//! `std`.
#![no_std]

use vlp_lamp::protocol::{COMMAND_MAX, REPLY_MAX};
use vlp_lamp::{Boot, Command, Lamp, STORE_LEN, Timer, Tone, ToneTiming, encode_command, lamp_key};

/// What firmware does at power-up and on one written frame: returns the
/// PWM compare value the LED would run with.
pub fn firmware_path(flash_a: &[u8; STORE_LEN], flash_b: &[u8; STORE_LEN], installation_key: &[u8; 32]) -> u32 {
    let mac = [0xC0, 0x4A, 0, 0, 0, 1];
    let boot = Boot::load(flash_a, flash_b, &Timer::BLE_SOC);
    let key = lamp_key(installation_key, mac);
    let mut lamp = Lamp::new(key, mac, Timer::BLE_SOC, &boot);
    let tone = Tone {
        frequency_mhz: 2_000_000,
        duty_bp: 5000,
    };
    let mut frame = [0u8; COMMAND_MAX];
    let n = encode_command(&key, mac, boot.stored.counter + 1, &Command::SetTone(tone), &mut frame);
    let mut reply = [0u8; REPLY_MAX];
    let _ = lamp.handle(&frame[..n], &mut reply);
    ToneTiming::new(&Timer::BLE_SOC, tone).map_or(0, |t| t.registers().compare)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}
