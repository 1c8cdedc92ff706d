/* STM32F405RG (netduinoplus2 in QEMU): 1 MiB flash, 128 KiB contiguous SRAM (SRAM1 112 KiB +
   SRAM2 16 KiB). The 64 KiB CCM at 0x10000000 is not used. One region per line (flip-link's
   parser needs that). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM : ORIGIN = 0x20000000, LENGTH = 128K
}
