//! Measurement hooks, built only with the `measure` feature (see `measure.sh` and `SIZES.md`).
//!
//! - Stack painting: before an inference, the free stack below the current stack pointer is filled
//!   with a known word; afterwards the lowest overwritten word gives the inference's peak stack.
//!   This reads and writes memory that no Rust object owns, which is why this module alone allows
//!   `unsafe`; the words it touches lie between the end of `.bss` (`__sheap`) and the live stack.
//! - Instruction windows: [`window`] runs a closure between calls of `appo_window_begin` and
//!   `appo_window_end`, whose addresses the QEMU plugin `qemu-plugin/insn_window.c` is given.
#![allow(unsafe_code)]

use core::hint::black_box;
use core::ptr;

/// The paint: a word that neither an address in RAM nor a small float is likely to equal.
const PAINT: u32 = 0x5a5a_c3c3;
/// Bytes painted below the stack pointer (an inference needs a few hundred).
const PAINT_BYTES: usize = 16 * 1024;
/// Bytes left unpainted just below the stack pointer, in case the painting loop spills.
const GUARD_BYTES: usize = 16;

unsafe extern "C" {
    /// End of `.bss` and `.uninit`, start of the free RAM below the stack (from cortex-m-rt).
    static __sheap: u32;
}

/// Marks the start of a counted window.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn appo_window_begin(token: u32) -> u32 {
    token.wrapping_add(0xb0)
}

/// Marks the end of a counted window.
#[unsafe(no_mangle)]
#[inline(never)]
pub extern "C" fn appo_window_end(token: u32) -> u32 {
    token.wrapping_add(0xe0)
}

/// Runs `f` inside one instruction-counting window.
// Not inlined, so that everything `f` puts on the stack lies below the caller's frame.
#[inline(never)]
pub fn window<R>(f: impl FnOnce() -> R) -> R {
    black_box(appo_window_begin(black_box(0)));
    let result = black_box(f());
    black_box(appo_window_end(black_box(0)));
    result
}

/// Runs `f` once in a [`window`] with the free stack painted, and returns its result and the
/// peak stack in bytes that the call used below the caller's frame.
// Inlined, so that the stack pointer read here is the caller's.
#[inline(always)]
pub fn inference<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let sp = cortex_m::register::msp::read() as usize;
    let top = sp - GUARD_BYTES;
    let bottom = (top - PAINT_BYTES).max(ptr::addr_of!(__sheap) as usize);
    for addr in (bottom..top).step_by(4) {
        // SAFETY: `[bottom, top)` is free RAM below the live stack: above the end of `.bss` and
        // below the caller's stack pointer, so no live object is overwritten.
        unsafe { ptr::write_volatile(addr as *mut u32, PAINT) };
    }
    let result = window(f);
    let lowest = (bottom..top)
        .step_by(4)
        // SAFETY: the same words as above, which only stack frames since painting have touched.
        .find(|&addr| unsafe { ptr::read_volatile(addr as *const u32) } != PAINT)
        .unwrap_or(top);
    (result, sp - lowest)
}
