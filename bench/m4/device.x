/* cortex-m-rt's `device` feature includes this file for the interrupt handlers' weak aliases
 * (PROVIDE(NAME = DefaultHandler)). The image names none: its `__INTERRUPTS` (src/main.rs) holds
 * the default handler in every entry. */
