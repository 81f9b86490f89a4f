// Host stand-ins for the sketch's hardware, and frame helpers for the tests.
//
// serial_tx_space()/serial_write() (report.h's byte port) capture everything the device sends;
// frames() decodes the capture with the real codec. send() encodes a host command with the codec
// and hands it to commands_handle() exactly as the sketch's loop does.
#ifndef ECCB_TEST_SUPPORT_H
#define ECCB_TEST_SUPPORT_H

#include <stdint.h>

#include <vector>

#include "commands.h"
#include "device.h"
#include "protocol.h"

extern std::vector<uint8_t> g_tx;  // bytes "sent" by the device
extern uint16_t g_tx_room;         // what serial_tx_space() reports
// An erased EEPROM's settings image (all 0xFF): the default settings, status BLANK.
const uint8_t* blank_eeprom();

// What a count means at the default counts per revolution (ECCB_ENCODER_CPR).
const CountScale& default_scale();
// Motion::init and the default settings' counts per revolution and gains, as a booted device has.
void init_motion(Motion* mo, const int32_t raw[2]);

std::vector<ProtoFrame> take_frames();  // decodes and clears the capture

// A device under test with its own clock (us) and encoder counts.
struct Bench {
    Device d;
    uint32_t now = 0;
    int32_t raw[2] = {0, 0};
    LinkStats link = {0, 0};

    Bench();  // booted from an erased EEPROM: the default settings
    explicit Bench(const uint8_t* eeprom);  // booted from this EEPROM image
    void frame(const uint8_t* bytes, size_t n);   // one encoded frame (with delimiter)
    void tick();                                  // now += 1 ms, then one control tick
    void ticks(int n) {
        for (int i = 0; i < n; ++i) {
            tick();
        }
    }
};

// The first frame of `type` in v; if none, a failed check and a frame of type 0xFF.
const ProtoFrame* find(const std::vector<ProtoFrame>& v, uint8_t type);
int count(const std::vector<ProtoFrame>& v, uint8_t type);

#endif  // ECCB_TEST_SUPPORT_H
