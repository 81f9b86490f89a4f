// The settings' EEPROM (the image of settings.h at address 0). AVR only.
#ifndef ECCB_STORAGE_H
#define ECCB_STORAGE_H

#include <stdint.h>

#include "device.h"

// The SETTINGS_IMAGE_SIZE bytes at EEPROM address 0, for device_init().
void storage_read(uint8_t* image);
// One step of a pending settings write: when the EEPROM is ready, the next byte (written only
// if it differs, 3.4 ms in the background). Called from every main-loop pass; costs a few
// cycles when nothing is pending.
void storage_service(Device* d);

#endif  // ECCB_STORAGE_H
