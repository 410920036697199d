/* QEMU's mps2-an386 (Arm MPS2 board with the AN386 Cortex-M4 FPGA image):
 * 4 MiB of SSRAM at 0x00000000 that the image boots from, 4 MiB of SSRAM at 0x20000000.
 * cortex-m-rt puts .data and .bss at the bottom of RAM and the stack at its top, growing down. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
