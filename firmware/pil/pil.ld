/* pil.ld - STM32F405RG memory map for the PIL build: 1 MiB flash at 0x08000000
   (aliased at 0 after reset), 128 KiB SRAM at 0x20000000; the stack at the top. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE pil_sections.ld
