/* pil_sections.ld - the PIL build's sections, included by each board's memory map
   (pil.ld, pil_mps2_an500.ld): vectors and code in FLASH, data and the stack in RAM. */
_estack = ORIGIN(RAM) + LENGTH(RAM);
_min_stack = 16K;

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : {
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx*) } > FLASH
    _sidata = LOADADDR(.data);
    .data : {
        . = ALIGN(4);
        _sdata = .;
        *(.data*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    .bss (NOLOAD) : {
        . = ALIGN(4);
        _sbss = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM
    end = .;
    _end = .;
    ASSERT(_estack - _ebss >= _min_stack, "pil.ld: less than 16 KiB left for the stack")
}
