// All outgoing frames: HELLO_REPLY, ACK/NACK, TELEMETRY, EVENT (docs/protocol.md section 4).
//
// Plain C++ over an abstract byte port, so the host's tests capture the exact frames the sketch
// sends. Every frame gets the device's 16-bit transmit counter as its header seq. Answers always
// go out (the port's write may wait for room); telemetry is dropped when the transmit buffer
// lacks room for it plus one answer (its tel_seq still counts, so the host sees the gap); events
// wait in a small queue until there is room.
#ifndef ECCB_REPORT_H
#define ECCB_REPORT_H

#include <stdint.h>

#include "config.h"
#include "protocol.h"

// Where frames go, bound at link time: serial.cpp on the AVR (the UART transmit ring), a capture
// buffer in the host's tests.
uint16_t serial_tx_space();                       // free bytes now
void serial_write(const uint8_t* data, uint8_t n);  // queue n bytes, waiting for room if needed

// Frames held back until the transmit buffer has room (written by the control tick and by
// commands, drained by the main loop).
struct EventQueue {
    enum { CAP = ECCB_EVENT_QUEUE };
    MsgEvent ev[CAP];
    uint8_t head;
    uint8_t count;
    uint8_t dropped;  // events lost to a full queue (saturating); not expected in practice

    void init() {
        head = 0;
        count = 0;
        dropped = 0;
    }
    void push(uint32_t t_us, uint8_t event, uint8_t wheel, uint16_t detail);
};

struct Reporter {
    uint16_t tx_seq;  // header seq of the next frame
    EventQueue events;

    void init() {
        tx_seq = 0;
        events.init();
    }
    // ACK(value) of command cmd_seq/cmd_type, or NACK(error, detail = value) if `nack`.
    void answer(bool nack, uint16_t cmd_seq, uint8_t cmd_type, uint8_t error, int32_t value);
    void hello_reply(const MsgHelloReply& m);
    // SETTINGS answering GET_SETTINGS `cmd_seq`: the record's bytes as they are (`record`,
    // PL_SET_SETTINGS bytes in the wire layout).
    void settings(uint16_t cmd_seq, const uint8_t* record);
    // Whether the port has room for a TELEMETRY frame and one answer besides (else the frame is
    // dropped, not delayed).
    bool telemetry_fits() const;
    // Completes and sends the frame whose payload of `len` bytes was written at
    // proto_payload_area(len, buf, ...) (for frames built in place: telemetry, settings).
    void finish(uint8_t type, uint8_t len, uint8_t* buf);
    // Sends queued events while there is room.
    void flush_events();

   private:
    void send(const uint8_t* frame, size_t n);
};

#endif  // ECCB_REPORT_H
