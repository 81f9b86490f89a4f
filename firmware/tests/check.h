// A tiny test harness for the firmware's host-built unit tests: no external framework.
//
//   TEST(name) { CHECK(cond); CHECK_EQ(a, b); CHECK_NEAR(a, b, tol); }
//
// Every TEST registers itself; main() (in test_main.cpp) runs them all, prints each failed check
// with its file and line, and exits non-zero if any failed. A test may also print numbers it
// measured (step response figures) with NOTE(...), which pytest shows on failure.
#ifndef ECCB_TEST_CHECK_H
#define ECCB_TEST_CHECK_H

#include <math.h>
#include <stdio.h>

struct TestCase {
    const char* name;
    void (*fn)();
    TestCase* next;
};

extern TestCase* g_tests;
extern int g_failures;
extern const char* g_current;

struct TestRegistrar {
    TestRegistrar(TestCase* t) {
        t->next = g_tests;
        g_tests = t;
    }
};

#define TEST(name)                                               \
    static void test_##name();                                   \
    static TestCase tc_##name = {#name, test_##name, 0};         \
    static TestRegistrar tr_##name(&tc_##name);                  \
    static void test_##name()

#define FAIL_AT(...)                                                  \
    do {                                                              \
        ++g_failures;                                                 \
        printf("FAIL %s (%s:%d): ", g_current, __FILE__, __LINE__);   \
        printf(__VA_ARGS__);                                          \
        printf("\n");                                                 \
    } while (0)

#define CHECK(cond)                            \
    do {                                       \
        if (!(cond)) {                         \
            FAIL_AT("CHECK(%s)", #cond);       \
        }                                      \
    } while (0)

#define CHECK_EQ(a, b)                                                        \
    do {                                                                      \
        const double va_ = (double)(a);                                       \
        const double vb_ = (double)(b);                                       \
        if (!(va_ == vb_)) {                                                  \
            FAIL_AT("CHECK_EQ(%s, %s): %.9g != %.9g", #a, #b, va_, vb_);      \
        }                                                                     \
    } while (0)

#define CHECK_NEAR(a, b, tol)                                                            \
    do {                                                                                 \
        const double va_ = (double)(a);                                                  \
        const double vb_ = (double)(b);                                                  \
        if (!(fabs(va_ - vb_) <= (double)(tol))) {                                       \
            FAIL_AT("CHECK_NEAR(%s, %s, %s): %.9g vs %.9g", #a, #b, #tol, va_, vb_);     \
        }                                                                                \
    } while (0)

#define NOTE(...)                       \
    do {                                \
        printf("  note %s: ", g_current); \
        printf(__VA_ARGS__);            \
        printf("\n");                   \
    } while (0)

#endif  // ECCB_TEST_CHECK_H
