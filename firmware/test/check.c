#include "check.h"

#include <stdlib.h>

unsigned long check_count;
unsigned long check_failures;
const char *check_context = "";

void check_fail(const char *file, int line, const char *what)
{
    check_failures++;
    fprintf(stderr, "%s:%d: FAILED %s [%s]\n", file, line, what, check_context);
}

typedef struct {
    const char *name;
    void (*run)(void);
} test_entry_t;

#define TEST_ENTRY(name) {#name, name},
static const test_entry_t tests[] = {TEST_LIST(TEST_ENTRY)};

int main(void)
{
    unsigned long failed_tests = 0;
    size_t n = sizeof tests / sizeof tests[0];
    for (size_t i = 0; i < n; i++) {
        unsigned long before = check_failures;
        unsigned long checks_before = check_count;
        check_context = "";
        tests[i].run();
        int ok = check_failures == before && check_count > checks_before;
        if (check_count == checks_before)
            fprintf(stderr, "%s: no checks ran\n", tests[i].name);
        printf("%s %s (%lu checks)\n", ok ? "ok" : "FAIL", tests[i].name,
               check_count - checks_before);
        if (!ok)
            failed_tests++;
    }
    printf("%lu tests, %lu checks, %lu failed checks, %lu failed tests\n", (unsigned long)n,
           check_count, check_failures, failed_tests);
    return failed_tests ? EXIT_FAILURE : EXIT_SUCCESS;
}
