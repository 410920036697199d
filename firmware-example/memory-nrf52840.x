/* Nordic nRF52840 (e.g. the nRF52840-DK, PCA10056), no SoftDevice: 1 MiB of flash at 0x00000000
 * and 256 KiB of RAM at 0x20000000 (nRF52840 Product Specification v1.7, section 4.2 "Memory").
 * With a SoftDevice, move FLASH's origin past it and RAM's origin past the RAM it reserves.
 * Selected by `cargo build --release --features nrf52840`; see README.md for probe-rs. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 256K
}
