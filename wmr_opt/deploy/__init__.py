"""Deploy to the PIC: the wmr-link protocol, the firmware C, its emulator and the serial link."""
