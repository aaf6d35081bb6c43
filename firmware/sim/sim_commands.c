/* The harness's commands on stdin and their answers on stdout (sim_commands.h). */
#define _GNU_SOURCE
#include "sim_commands.h"

#include <errno.h>
#include <math.h>
#include <poll.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "sim_harness.h"
#include "sim_imu.h"
#include "sim_inputs.h"
#include "sim_link.h"
#include "sim_plant.h"
#include "sim_profile.h"
#include "sim_reset.h"
#include "sim_run.h"
#include "sim_wheels.h"

static avr_t *avr;

static void reply(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stdout, fmt, ap);
    va_end(ap);
    fputc('\n', stdout);
    fflush(stdout);
}

static int hex_decode(const char *s, uint8_t *out, size_t cap)
{
    size_t n = 0;
    while (s[0] && s[1] && n < cap) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1)
            return -1;
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return (int)n;
}

int commands_input(const char *line, char *answer, size_t n)
{
    int done = ext_body_command(line, answer, n);
    if (done == 0)
        done = inputs_command(line, answer, n);
    return done != 0 ? done : imu_command(line, answer, n);
}

/* Real time with the built-in motors: input commands (estop open|closed, driver-fault 0|1,
 * supply VOLTS) typed on stdin, each answered on stdout. Never waits: a look per slice. */
void commands_real_time(void)
{
    static bool stdin_closed;
    static char pending[512];
    static size_t used;
    if (stdin_closed)
        return;
    struct pollfd pfd = {.fd = 0, .events = POLLIN};
    if (poll(&pfd, 1, 0) <= 0 || !(pfd.revents & (POLLIN | POLLHUP)))
        return;
    ssize_t n = read(0, pending + used, sizeof pending - 1 - used);
    if (n < 0 && (errno == EIO || errno == EAGAIN || errno == EINTR))
        return; /* a background job reading its terminal (SIGTTIN ignored): later, maybe */
    if (n <= 0) {
        stdin_closed = true; /* /dev/null, or the end of a pipe: no commands */
        return;
    }
    used += (size_t)n;
    pending[used] = 0;
    char *start = pending, *end;
    while ((end = strchr(start, '\n')) != NULL) {
        *end = 0;
        char answer[160];
        if (start[0] && commands_input(start, answer, sizeof answer) == 0)
            snprintf(answer, sizeof answer, "error unknown command: %s", start);
        if (start[0])
            reply("%s", answer);
        start = end + 1;
    }
    used = strlen(start);
    memmove(pending, start, used + 1);
    if (used == sizeof pending - 1)
        used = 0; /* a line longer than the buffer: dropped */
}

static void reply_state(void)
{
    char buf[2048];
    int n = snprintf(buf, sizeof buf, "state t_us=%.3f cycles=%llu slept=%llu",
             cycles_to_s(avr->cycle) * 1e6, (unsigned long long)avr->cycle,
             (unsigned long long)load_slept_cycles());
    const char *keys[] = {"speed", "angle", "edges", "duty", "dir", "enabled"};
    for (int k = 0; k < 6; k++) {
        n += snprintf(buf + n, sizeof buf - n, " %s=", keys[k]);
        for (int i = 0; i < N_WHEELS; i++) {
            wheel_t *wh = &wheels[i];
            double t = cycles_to_s(avr->cycle - wh->seg_start);
            const char *sep = i ? "," : "";
            switch (k) {
            case 0: n += snprintf(buf + n, sizeof buf - n, "%s%.9g", sep, wheel_speed_at(wh, t)); break;
            case 1: /* from the power-up angle (the cells start mid-edge) */
                n += snprintf(buf + n, sizeof buf - n, "%s%.12g", sep,
                              wheel_angle_at(wh, t) - (ext_plant ? 0.0 : 0.5 * edge_rad));
                break;
            case 2:
                n += snprintf(buf + n, sizeof buf - n, "%s%lld", sep, (long long)wh->pos);
                break;
            case 3: n += snprintf(buf + n, sizeof buf - n, "%s%.6f", sep, wh->duty); break;
            case 4: n += snprintf(buf + n, sizeof buf - n, "%s%d", sep, wh->dir); break;
            case 5: n += snprintf(buf + n, sizeof buf - n, "%s%d", sep, wh->enabled); break;
            }
        }
    }
    snprintf(buf + n, sizeof buf - n,
         " pc=0x%05x cpu=%s load_worst=%.6f load_mean=%.6f tx_bytes=%llu rx_bytes=%llu"
         " tx_dropped=%llu",
         (unsigned)avr->pc,
         avr->state == cpu_Running    ? "running"
         : avr->state == cpu_Sleeping ? "sleeping"
                                      : "stopped",
         load_worst(), load_mean(),
         (unsigned long long)sim_link.tx_bytes, (unsigned long long)sim_link.rx_bytes,
         (unsigned long long)sim_link.tx_dropped);
    size_t used_inputs = strlen(buf);
    inputs_state(buf + used_inputs, sizeof buf - used_inputs);
    used_inputs = strlen(buf);
    imu_state(buf + used_inputs, sizeof buf - used_inputs);
    if (ext_plant) {
        size_t used = strlen(buf);
        snprintf(buf + used, sizeof buf - used, " plant_requests=%llu plant_cuts=%llu",
                 (unsigned long long)ext_requests, (unsigned long long)ext_cuts);
    }
    reply("%s", buf);
}

void commands_lockstep(avr_t *a, volatile sig_atomic_t *stop_requested)
{
    avr = a;
    char line[1 << 16];
    while (!*stop_requested && fgets(line, sizeof line, stdin)) {
        char cmd[32] = "";
        char arg[sizeof line] = "";
        double x = 0;
        unsigned addr = 0, len = 0;
        int i = 0, on = 0;
        line[strcspn(line, "\r\n")] = 0;
        if (sscanf(line, "%31s", cmd) != 1)
            continue;
        if (!strcmp(cmd, "run") && sscanf(line, "run %lf", &x) == 1) {
            avr_cycle_count_t target = (avr_cycle_count_t)llround(x * F_CPU_HZ / 1e6);
            link_read_host();
            run_until(target);
            if (!run_cpu_alive())
                reply("error cpu stopped (state %d) at t_us=%.3f", avr->state,
                      cycles_to_s(avr->cycle) * 1e6);
            else
                reply("ok %.3f", cycles_to_s(avr->cycle) * 1e6);
        } else if (!strcmp(cmd, "state")) {
            reply_state();
        } else if (!strcmp(cmd, "peek") && sscanf(line, "peek %x %u", &addr, &len) == 2) {
            if (addr + len > (unsigned)avr->ramend + 1 || len > 1024) {
                reply("error peek out of range");
                continue;
            }
            char out[2100];
            for (unsigned k = 0; k < len; k++)
                sprintf(out + 2 * k, "%02x", avr->data[addr + k]);
            out[2 * len] = 0;
            reply("ok %s", out);
        } else if (!strcmp(cmd, "poke") && sscanf(line, "poke %x %s", &addr, arg) == 2) {
            uint8_t data[1024];
            int n = hex_decode(arg, data, sizeof data);
            if (n < 0 || addr + (unsigned)n > (unsigned)avr->ramend + 1) {
                reply("error poke");
                continue;
            }
            memcpy(avr->data + addr, data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "inject") && sscanf(line, "inject %s", arg) == 1) {
            uint8_t data[4096];
            int n = hex_decode(arg, data, sizeof data);
            if (n > 0)
                link_write_host(data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "feed") && sscanf(line, "feed %s", arg) == 1) {
            uint8_t data[4096];
            int n = hex_decode(arg, data, sizeof data);
            if (n > 0)
                link_queue_rx(data, (size_t)n);
            reply("ok");
        } else if (!strcmp(cmd, "unplug")) {
            link_close_pty();
            reply("ok");
        } else if (!strcmp(cmd, "replug")) {
            if (!link_is_open())
                link_open_pty();
            reply("ok %s", sim_link.pty_name);
        } else if (!strcmp(cmd, "reset")) {
            reset_board(strstr(line, "same-boot") != NULL);
            reply("ok");
        } else if (!strcmp(cmd, "stall") && sscanf(line, "stall %d %d", &i, &on) == 2 &&
                   i >= 1 && i <= N_WHEELS) {
            if (ext_plant) {
                reply("error stall: the external plant models the wheels (not with "
                      "--external-plant)");
                continue;
            }
            wheels[i - 1].stalled = on != 0;
            reply("ok");
        } else if (!strcmp(cmd, "faults") &&
                   sscanf(line, "faults %lf %lf %lf %lf", &sim_link.drop_tx, &sim_link.garble_tx,
                          &sim_link.drop_rx, &sim_link.garble_rx) == 4) {
            reply("ok");
        } else if (!strcmp(cmd, "deaf") && sscanf(line, "deaf %d", &on) == 1) {
            sim_link.deaf = on != 0;
            reply("ok");
        } else if (!strcmp(cmd, "load-reset")) {
            load_reset();
            reply("ok");
        } else if (!strcmp(cmd, "profile") && sscanf(line, "profile %s", arg) == 1) {
            if (!profile_on())
                reply("error profile: start the harness with --profile PATH");
            else if (profile_write(arg) != 0)
                reply("error profile: cannot write %s: %s", arg, strerror(errno));
            else
                reply("ok");
        } else if (!strcmp(cmd, "quit")) {
            reply("ok");
            break;
        } else {
            char answer[160];
            if (commands_input(line, answer, sizeof answer) != 0)
                reply("%s", answer);
            else
                reply("error unknown command: %s", line);
        }
    }
}

