/* pil_mps2_an500.ld - MPS2 AN500 (Cortex-M7) memory map for the PIL build: code in the
   4 MiB SSRAM1 at 0 (where the vector table is read at reset), data in SSRAM2 at
   0x20000000 (its first 128 KiB used, as the STM32F405 map gives); the stack at the top. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 1024K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE pil_sections.ld
