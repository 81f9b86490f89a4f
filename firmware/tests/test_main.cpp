// Runs every registered TEST; exit status 1 if any check failed. Usage: host_tests [name-filter]
#include <string.h>

#include "check.h"

TestCase* g_tests = 0;
int g_failures = 0;
const char* g_current = "";

int main(int argc, char** argv) {
    // Registration prepends; run in source order by reversing the list first.
    TestCase* rev = 0;
    while (g_tests) {
        TestCase* t = g_tests;
        g_tests = t->next;
        t->next = rev;
        rev = t;
    }
    int run = 0;
    for (TestCase* t = rev; t; t = t->next) {
        if (argc > 1 && !strstr(t->name, argv[1])) {
            continue;
        }
        g_current = t->name;
        const int before = g_failures;
        t->fn();
        ++run;
        printf("%s %s\n", g_failures == before ? "ok  " : "FAIL", t->name);
    }
    printf("%d tests, %d failed checks\n", run, g_failures);
    return (g_failures == 0 && run > 0) ? 0 : 1;
}
