"""Hardware backends: serial board protocol, DA card, and a board emulator."""
