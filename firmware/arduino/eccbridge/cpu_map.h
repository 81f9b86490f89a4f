// Pin and register map per board (as Grbl's cpu_map.h). AVR only: included by the hardware
// drivers (serial, encoders, motors, board), never by the host-tested logic.
//
// Wiring, the same Arduino pin numbers on both boards except encoder channel B:
//
//   function              Uno (ATmega328P)       Mega 2560
//   encoder 0 A           D2  PD2 INT0           D2  PE4 INT4
//   encoder 1 A           D3  PD3 INT1           D3  PE5 INT5
//   encoder 0 B           D4  PD4 PCINT20        D18 PD3 INT3
//   encoder 1 B           D7  PD7 PCINT23        D19 PD2 INT2
//   motor 0 PWM           D5  OC0B (Timer0)      D5  OC3A (Timer3)
//   motor 1 PWM           D6  OC0A (Timer0)      D6  OC4A (Timer4)
//   motor 0 IN1 / IN2     D8 / D9                D8 / D9
//   motor 1 IN1 / IN2     D10 / D11              D10 / D11
//   driver STBY           D12                    D12
//   fault LED             D13 (LED_BUILTIN)      D13
//   sync LED (camera)     A0  PC0                A0  PF0
//   UART                  D0/D1 (USART0)         D0/D1 (USART0)
//
// H-bridge: TB6612FNG style, two direction pins per motor: IN1 high / IN2 low = positive duty
// (phi increasing), IN1 low / IN2 high = negative, both low with PWM low = off (coast). An
// L298N takes the same signals (PWM to ENA/ENB). A driver with one direction pin (or an
// inverter between IN1 and IN2) uses IN1 only. STBY is high while the motors may run and low
// while the emergency stop is latched (TB6612 standby; leave it unconnected on an L298N).
//
// Why these pins: encoder A must be on external interrupts 2 and 3; PWM on 5 and 6 is Timer0's
// fast PWM (the only PWM the simavr emulator models, and millis()/micros() keep working); the
// direction pins avoid the UART, the encoder pins and the PWM pins; the sync LED takes the first
// analog pin, free on both boards, on a port nothing else writes (so no interrupt masking). On the Uno all four encoder
// inputs are on port D, so every encoder interrupt decodes from one PIND read. The Mega has no
// pin-change interrupt near D4/D7, so B moves to two more external interrupts (D18/D19, the
// otherwise unused Serial1 pins).
#ifndef ECCB_CPU_MAP_H
#define ECCB_CPU_MAP_H

#include <avr/io.h>

#define PIN_PWM0 5
#define PIN_PWM1 6
#define PIN_M0_IN1 8
#define PIN_M0_IN2 9
#define PIN_M1_IN1 10
#define PIN_M1_IN2 11
#define PIN_STBY 12
#define PIN_FAULT_LED 13
#define PIN_SYNC_LED A0  // 14 on the Uno, 54 on the Mega

#if defined(__AVR_ATmega328P__)

#define ECCB_CPU_UNO 1
#define PIN_ENC0_A 2
#define PIN_ENC1_A 3
#define PIN_ENC0_B 4
#define PIN_ENC1_B 7

// Quadrature state of a wheel, (A << 1) | B, from one read of the input port.
#define ENC0_STATE(pind) ((uint8_t)((((pind) >> 1) & 0x02u) | (((pind) >> 4) & 0x01u)))  // PD2, PD4
#define ENC1_STATE(pind) ((uint8_t)((((pind) >> 2) & 0x02u) | (((pind) >> 7) & 0x01u)))  // PD3, PD7
#define ENC_PORT_READ() (PIND)
// The four inputs, for their direction and pull-up bits (all on port D).
#define ENC_DDR DDRD
#define ENC_PORT PORTD
#define ENC_BITS (_BV(2) | _BV(3) | _BV(4) | _BV(7))

// UART0
#define ECCB_UART_RX_vect USART_RX_vect
#define ECCB_UART_UDRE_vect USART_UDRE_vect

// Outputs as port bits, written directly (a few cycles, safe in any interrupt). PWM: Timer0 in
// the fast PWM mode the Arduino core sets up; a duty is the compare register plus the COM bit
// that connects it to the pin (0 = COM off and the pin low, as analogWrite(0) does).
#define PWM0_OCR OCR0B  // D5
#define PWM0_TCCR TCCR0A
#define PWM0_COM _BV(COM0B1)
#define PWM0_PORT PORTD
#define PWM0_BIT _BV(5)
#define PWM1_OCR OCR0A  // D6
#define PWM1_TCCR TCCR0A
#define PWM1_COM _BV(COM0A1)
#define PWM1_PORT PORTD
#define PWM1_BIT _BV(6)
#define M0_IN1_PORT PORTB  // D8
#define M0_IN1_BIT _BV(0)
#define M0_IN2_PORT PORTB  // D9
#define M0_IN2_BIT _BV(1)
#define M1_IN1_PORT PORTB  // D10
#define M1_IN1_BIT _BV(2)
#define M1_IN2_PORT PORTB  // D11
#define M1_IN2_BIT _BV(3)
#define STBY_PORT PORTB  // D12
#define STBY_BIT _BV(4)
#define LED_PORT PORTB  // D13
#define LED_BIT _BV(5)
// Direction registers of the outputs: D5, D6 on port D, D8-D13 on port B.
#define PWM_DDR DDRD
#define PWM_DDR_BITS (PWM0_BIT | PWM1_BIT)
#define BRIDGE_DDR DDRB  // IN1/IN2 of both motors and STBY
#define BRIDGE_DDR_BITS (M0_IN1_BIT | M0_IN2_BIT | M1_IN1_BIT | M1_IN2_BIT | STBY_BIT)
#define LED_DDR DDRB
#define SYNC_PORT PORTC  // A0
#define SYNC_DDR DDRC
#define SYNC_BIT _BV(0)

#elif defined(__AVR_ATmega2560__)

#define ECCB_CPU_MEGA 1
#define PIN_ENC0_A 2
#define PIN_ENC1_A 3
#define PIN_ENC0_B 18
#define PIN_ENC1_B 19

#define ENC0_STATE_M() ((uint8_t)(((PINE >> 3) & 0x02u) | ((PIND >> 3) & 0x01u)))  // PE4, PD3
#define ENC1_STATE_M() ((uint8_t)(((PINE >> 4) & 0x02u) | ((PIND >> 2) & 0x01u)))  // PE5, PD2
// The four inputs, for their direction and pull-up bits: A on port E, B on port D.
#define ENC_A_DDR DDRE
#define ENC_A_PORT PORTE
#define ENC_A_BITS (_BV(4) | _BV(5))
#define ENC_B_DDR DDRD
#define ENC_B_PORT PORTD
#define ENC_B_BITS (_BV(3) | _BV(2))

#define ECCB_UART_RX_vect USART0_RX_vect
#define ECCB_UART_UDRE_vect USART0_UDRE_vect

// Outputs as port bits (see the Uno's). PWM: Timers 3 and 4 in the core's 8-bit phase-correct
// mode (490 Hz).
#define PWM0_OCR OCR3A  // D5 = PE3
#define PWM0_TCCR TCCR3A
#define PWM0_COM _BV(COM3A1)
#define PWM0_PORT PORTE
#define PWM0_BIT _BV(3)
#define PWM1_OCR OCR4A  // D6 = PH3
#define PWM1_TCCR TCCR4A
#define PWM1_COM _BV(COM4A1)
#define PWM1_PORT PORTH
#define PWM1_BIT _BV(3)
#define M0_IN1_PORT PORTH  // D8
#define M0_IN1_BIT _BV(5)
#define M0_IN2_PORT PORTH  // D9
#define M0_IN2_BIT _BV(6)
#define M1_IN1_PORT PORTB  // D10
#define M1_IN1_BIT _BV(4)
#define M1_IN2_PORT PORTB  // D11
#define M1_IN2_BIT _BV(5)
#define STBY_PORT PORTB  // D12
#define STBY_BIT _BV(6)
#define LED_PORT PORTB  // D13
#define LED_BIT _BV(7)
// Direction registers of the outputs (each port's DDR), as pinMode(pin, OUTPUT) sets them.
#define PWM0_DDR DDRE
#define PWM1_DDR DDRH
#define M0_DDR DDRH  // IN1, IN2
#define M1_DDR DDRB  // IN1, IN2, and STBY and the LED
#define LED_DDR DDRB
#define SYNC_PORT PORTF  // A0
#define SYNC_DDR DDRF
#define SYNC_BIT _BV(0)

#else
#error "eccbridge supports the ATmega328P (Uno) and the ATmega2560 (Mega 2560)"
#endif

#define ECCB_OUT_HIGH(port, bit) ((port) |= (uint8_t)(bit))
#define ECCB_OUT_LOW(port, bit) ((port) &= (uint8_t) ~(bit))
#define ECCB_OUT_SET(port, bit, on) ((on) ? ECCB_OUT_HIGH(port, bit) : ECCB_OUT_LOW(port, bit))

#endif  // ECCB_CPU_MAP_H
