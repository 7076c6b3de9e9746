/* QEMU mps2-an386 (Cortex-M4F): code in the 4 MiB ZBT SSRAM1 at 0; data, stack and the checks'
   workspace arena in the 16 MiB PSRAM at 0x21000000 (the 4 MiB SSRAM2/3 at 0x20000000 is too small
   for several frame-sized workspaces at once). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x21000000, LENGTH = 16M
}
