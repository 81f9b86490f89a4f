// The settings' EEPROM (see storage.h). AVR only.
#include "storage.h"

#include <Arduino.h>
#include <avr/eeprom.h>

#include "settings.h"

void storage_read(uint8_t* image) { eeprom_read_block(image, (const void*)0, SETTINGS_IMAGE_SIZE); }

void storage_service(Device* d) {
    if (!d->settings_out.busy() || !eeprom_is_ready()) {
        return;
    }
    uint8_t addr;
    uint8_t value;
    if (device_settings_write(d, micros(), &addr, &value)) {
        eeprom_update_byte((uint8_t*)(uintptr_t)addr, value);
    }
}
