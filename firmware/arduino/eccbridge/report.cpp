// Outgoing frames (see report.h). Plain C++.
#include "report.h"

#include <string.h>

void EventQueue::push(uint32_t t_us, uint8_t event, uint8_t wheel, uint16_t detail) {
    if (count >= CAP) {
        if (dropped != 0xFF) {
            ++dropped;
        }
        return;
    }
    MsgEvent& e = ev[(uint8_t)(head + count) % CAP];
    e.t_us = t_us;
    e.event = event;
    e.wheel = wheel;
    e.detail = detail;
    ++count;
}

void Reporter::send(const uint8_t* frame, size_t n) {
    if (n != 0) {
        serial_write(frame, (uint8_t)n);
        ++tx_seq;
    }
}

// ACK and NACK share their layout (NACK's error where ACK's reserved 0 is): one encoder, written
// in place, for both.
static_assert(PL_ACK == PL_NACK && OFF_ACK_CMD_SEQ == OFF_NACK_CMD_SEQ &&
                  OFF_ACK_CMD_TYPE == OFF_NACK_CMD_TYPE && OFF_ACK_RESERVED == OFF_NACK_ERROR &&
                  OFF_ACK_VALUE == OFF_NACK_DETAIL,
              "ACK and NACK must share their layout");

void Reporter::answer(bool nack, uint16_t cmd_seq, uint8_t cmd_type, uint8_t error,
                      int32_t value) {
    uint8_t buf[PROTO_MAX_FRAME];
    uint8_t* p = proto_payload_area(PL_ACK, buf, sizeof buf);
    proto_put_u16(p + OFF_ACK_CMD_SEQ, cmd_seq);
    proto_put_u8(p + OFF_ACK_CMD_TYPE, cmd_type);
    proto_put_u8(p + OFF_ACK_RESERVED, nack ? error : 0);
    proto_put_i32(p + OFF_ACK_VALUE, value);
    finish(nack ? MSG_NACK : MSG_ACK, PL_ACK, buf);
}

void Reporter::hello_reply(const MsgHelloReply& m) {
    uint8_t buf[PROTO_MAX_FRAME];
    send(buf, encode_hello_reply(m, tx_seq, 0, buf, sizeof buf));
}

void Reporter::settings(uint16_t cmd_seq, const uint8_t* record) {
    uint8_t buf[PROTO_MAX_FRAME];
    uint8_t* p = proto_payload_area(PL_SETTINGS, buf, sizeof buf);
    proto_put_u16(p + OFF_SETTINGS_CMD_SEQ, cmd_seq);
    memcpy(p + OFF_SETTINGS_COUNTS_PER_REV, record, PL_SET_SETTINGS);
    finish(MSG_SETTINGS, PL_SETTINGS, buf);
}

void Reporter::finish(uint8_t type, uint8_t len, uint8_t* buf) {
    send(buf, proto_finish_frame(type, tx_seq, 0, len, buf));
}

bool Reporter::telemetry_fits() const {
    return serial_tx_space() >= proto_wire_size(PL_TELEMETRY) + ECCB_TX_RESERVE;
}

void Reporter::flush_events() {
    while (events.count != 0 && serial_tx_space() >= proto_wire_size(PL_EVENT)) {
        uint8_t buf[PROTO_MAX_FRAME];
        send(buf, encode_event(events.ev[events.head], tx_seq, 0, buf, sizeof buf));
        events.head = (uint8_t)((events.head + 1) % EventQueue::CAP);
        --events.count;
    }
}
