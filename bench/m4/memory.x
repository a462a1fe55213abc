/* QEMU's mps2-an386 (Cortex-M4) and mps2-an500 (Cortex-M7) memory map (hw/arm/mps2.c):
 * ZBT SSRAM1, 4 MB at 0x00000000, holds the image (the board's "flash": it is where the vector
 * table is fetched from); ZBT SSRAM2&3, 4 MB at 0x20000000, is the RAM. Real STM32F4 parts at
 * 168 MHz have 192-256 KB of RAM: bench/run.sh reports the image's RAM against that as well. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
