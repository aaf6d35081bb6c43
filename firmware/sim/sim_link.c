/* The board's USART0 <-> a pseudo-terminal (sim_link.h). */
#define _GNU_SOURCE
#include "sim_link.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include <avr_uart.h>
#include <sim_cycle_timers.h>
#include <sim_io.h>
#include <sim_irq.h>

/* ATmega2560 data-space addresses (avr-libc iomxx0_1.h). */
enum { R_UCSR0A = 0xC0, R_UCSR0B = 0xC1, R_UCSR0C = 0xC2, R_UBRR0L = 0xC4, R_UBRR0H = 0xC5 };

sim_link_t sim_link;

static avr_t *avr;
static int pty_master = -1;
static bool host_has_port; /* some process has the pty's slave side open */
static void (*on_host_open)(void);
static double (*rand01)(void);

/* host -> firmware queue */
static uint8_t rx_queue[8192];
static size_t rx_head, rx_len;
static bool rx_line_busy;  /* the line timer is delivering queued bytes, one per byte time */
static avr_irq_t *uart_in_irq;
static avr_uart_t *uart0;  /* simavr's USART0, for its byte time (uart_timing_write) */

static void die(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("omni_base_sim: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    if (sim_link.path)
        unlink(sim_link.path);
    exit(2);
}


/* The byte time silicon has, written into simavr's USART0 after each write to a register it
 * depends on. simavr 1.6 computes it only when UBRR0L is written, from the U2X0 it sees then,
 * and always counts a parity bit: 11 bit periods for 8N1 instead of 10. A real USART sends
 * start + data + parity (if enabled) + stop bits, whatever order the registers were written in. */
static void uart_timing_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)param;
    if (addr == R_UCSR0C || addr == R_UBRR0H)
        avr_core_watch_write(a, addr, v); /* only this hook is on them: store the value */
    if (!uart0)
        return;
    uint8_t ucsra = a->data[R_UCSR0A], ucsrb = a->data[R_UCSR0B], ucsrc = a->data[R_UCSR0C];
    uint32_t ubrr = a->data[R_UBRR0L] | ((uint32_t)(a->data[R_UBRR0H] & 0x0F) << 8);
    static const int data_bits[8] = {5, 6, 7, 8, 8, 8, 8, 9};
    int bits = 1 + data_bits[((ucsrc >> 1) & 3) | ((ucsrb & (1 << 2)) ? 4 : 0)] +
               ((ucsrc & 0x20) ? 1 : 0) /* UPM01: parity on */ + ((ucsrc & 0x08) ? 2 : 1);
    uint32_t cycles_per_bit = (ubrr + 1) * ((ucsra & 0x02) ? 8u : 16u); /* U2X0 */
    uart0->cycles_per_byte = (avr_cycle_count_t)cycles_per_bit * (avr_cycle_count_t)bits;
}

static avr_uart_t *find_uart0(void)
{
    for (avr_io_t *io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
            return (avr_uart_t *)io;
    return NULL;
}

static bool receiver_on(void)
{
    return (avr->data[R_UCSR0B] & 0x10) != 0; /* RXEN0 */
}

/* Host bytes reach the UART at the line's byte rate, one per byte time whatever the firmware
 * does, as on a wire (simavr's own receive FIFO holds them until the firmware reads). Bytes
 * written while the receiver is off wait for it (see docs/firmware-sim.md). */
static avr_cycle_count_t rx_line_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    while (rx_len > 0 && receiver_on()) {
        uint8_t byte = rx_queue[rx_head];
        rx_head = (rx_head + 1) % sizeof rx_queue;
        rx_len--;
        if (sim_link.drop_rx > 0.0 && rand01() < sim_link.drop_rx)
            continue; /* lost on the line: the next byte takes its place in time */
        if (sim_link.garble_rx > 0.0 && rand01() < sim_link.garble_rx)
            byte = (uint8_t)(rand01() * 256.0);
        sim_link.rx_bytes++;
        avr_raise_irq(uart_in_irq, byte);
        return when + (uart0 ? uart0->cycles_per_byte : 1360);
    }
    rx_line_busy = false;
    return 0;
}

static void start_rx_line(void)
{
    if (rx_line_busy || rx_len == 0 || !receiver_on())
        return;
    rx_line_busy = true;
    avr_cycle_timer_register(avr, 1, rx_line_timer, NULL);
}

void link_queue_rx(const uint8_t *data, size_t n)
{
    for (size_t i = 0; i < n && rx_len < sizeof rx_queue; i++) {
        rx_queue[(rx_head + rx_len) % sizeof rx_queue] = data[i];
        rx_len++;
    }
    start_rx_line();
}

static void uart_xon(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (value)
        start_rx_line(); /* the receiver was (re)enabled */
}

void link_write_host(const uint8_t *data, size_t n)
{
    if (pty_master < 0) {
        sim_link.tx_dropped += n;
        return;
    }
    ssize_t w = write(pty_master, data, n);
    /* EIO: nobody has the port open; EAGAIN: the host does not read. The USB bridge drops it. */
    if (w < 0)
        sim_link.tx_dropped += n;
    else if ((size_t)w < n)
        sim_link.tx_dropped += n - (size_t)w;
}

static void uart_out(avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    uint8_t byte = (uint8_t)value;
    sim_link.tx_bytes++;
    if (sim_link.drop_tx > 0.0 && rand01() < sim_link.drop_tx)
        return;
    if (sim_link.garble_tx > 0.0 && rand01() < sim_link.garble_tx)
        byte = (uint8_t)(rand01() * 256.0);
    link_write_host(&byte, 1);
}

static void watch_host_open(void)
{
    /* the master reads POLLHUP while no process has the slave open */
    struct pollfd pfd = {.fd = pty_master, .events = POLLIN};
    bool open_now = poll(&pfd, 1, 0) >= 0 && !(pfd.revents & POLLHUP);
    if (open_now && !host_has_port && sim_link.reset_on_open)
        on_host_open(); /* DTR falls when the host opens the port: the board resets */
    host_has_port = open_now;
}

void link_read_host(void)
{
    if (pty_master < 0)
        return;
    watch_host_open();
    if (sim_link.deaf)
        return;
    uint8_t buf[512];
    for (;;) {
        size_t room = sizeof rx_queue - rx_len;
        if (room == 0)
            break;
        ssize_t n = read(pty_master, buf, room < sizeof buf ? room : sizeof buf);
        if (n <= 0)
            break; /* EAGAIN: nothing; EIO: no host has the port open */
        link_queue_rx(buf, (size_t)n);
    }
}

void link_open_pty(void)
{
    int master, slave;
    if (openpty(&master, &slave, sim_link.pty_name, NULL, NULL) < 0)
        die("openpty: %s", strerror(errno));
    struct termios tio;
    tcgetattr(slave, &tio);
    cfmakeraw(&tio); /* before any host opens it: no echo, no CR/LF mangling */
    tcsetattr(slave, TCSANOW, &tio);
    close(slave);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    pty_master = master;
    host_has_port = false;
    if (sim_link.path) {
        char tmp[4096];
        snprintf(tmp, sizeof tmp, "%s.tmp%d", sim_link.path, (int)getpid());
        unlink(tmp);
        if (symlink(sim_link.pty_name, tmp) < 0 || rename(tmp, sim_link.path) < 0)
            die("cannot link %s -> %s: %s", sim_link.path, sim_link.pty_name, strerror(errno));
    }
}

void link_close_pty(void)
{
    if (pty_master >= 0) {
        close(pty_master);
        pty_master = -1;
    }
    if (sim_link.path)
        unlink(sim_link.path);
    rx_head = rx_len = 0;
}

bool link_is_open(void)
{
    return pty_master >= 0;
}

void link_drop_rx(void)
{
    rx_line_busy = false;
    rx_head = rx_len = 0;
}

bool link_attach(avr_t *a, void (*host_opened)(void), double (*uniform)(void))
{
    avr = a;
    on_host_open = host_opened;
    rand01 = uniform;
    uint32_t uart_ioctl = AVR_IOCTL_UART_GETIRQ('0');
    uart_in_irq = avr_io_getirq(avr, uart_ioctl, UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, uart_ioctl, UART_IRQ_OUTPUT), uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, uart_ioctl, UART_IRQ_OUT_XON), uart_xon, NULL);
    uart0 = find_uart0();
    if (!uart0)
        return false;
    avr_register_io_write(avr, R_UCSR0A, uart_timing_write, NULL);
    avr_register_io_write(avr, R_UCSR0C, uart_timing_write, NULL);
    avr_register_io_write(avr, R_UBRR0L, uart_timing_write, NULL);
    avr_register_io_write(avr, R_UBRR0H, uart_timing_write, NULL);
    return true;
}
