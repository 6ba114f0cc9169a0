"""Cross-compile an export for microcontrollers, run it on an emulator, check its commands
against the host's and count its cost per step (issue 16, "Embedded targets").

Targets (:data:`TARGETS`):

- ``avr``: ATmega328P (the AutomationShield MagnetoShield's Arduino Uno) with ``avr-gcc``,
  run on ``simavr`` at 16 MHz. simavr is cycle-accurate: Timer1 (prescaler 1, overflows
  counted) measures the cycles of every ``NAME_step``. avr-gcc's ``double`` is 32 bits, so
  AVR runs the ``--float32`` export.
- ``cortex-m3``: ``arm-none-eabi-gcc -mcpu=cortex-m3`` (soft float) on qemu's ``mps2-an385``;
- ``cortex-m4``: ``-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard`` on ``mps2-an386``.
  qemu is not cycle-accurate: run with ``-icount shift=0`` it advances its virtual clock by
  1 ns per executed instruction, and SysTick (25 MHz on the MPS2 boards) timing the whole
  run of ``K`` steps gives the **instructions** per step (resolution 40 instructions per
  run; the timer's 24-bit reloads counted by its interrupt, so a run may exceed 2^24 ticks =
  6.7e8 instructions: the MPC's). Cycles on silicon are
  at least that (Cortex-M3/M4: 1 cycle for most data processing, 2 for loads, 2-4 for taken
  branches, 1 for single-precision FPU multiply/add), so the table's Cortex-M figures are
  lower bounds at zero wait states.

Every target prints each command as the hexadecimal bits of the float (or double), so the
comparison with the host is exact; :func:`run_on_target` returns them with the counts.
"""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maglab.errors import MaglabError, ParameterError

__all__ = ["TARGETS", "Footprint", "Target", "TargetRun", "footprint", "missing_tools",
           "run_on_target"]


@dataclass(frozen=True)
class Target:
    name: str
    compiler: str
    cflags: tuple[str, ...]
    emulator: str
    clock_hz: float
    counts: str  # "cycles" or "instructions"


TARGETS = {
    "avr": Target("avr", "avr-gcc", ("-mmcu=atmega328p", "-DF_CPU=16000000UL", "-Os"),
                  "simavr", 16e6, "cycles"),
    "cortex-m3": Target("cortex-m3", "arm-none-eabi-gcc",
                        ("-mcpu=cortex-m3", "-mthumb", "-O2"), "qemu-system-arm", 72e6,
                        "instructions"),
    "cortex-m4": Target("cortex-m4", "arm-none-eabi-gcc",
                        ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard",
                         "-O2"), "qemu-system-arm", 72e6, "instructions"),
}
_MACHINE = {"cortex-m3": "mps2-an385", "cortex-m4": "mps2-an386"}
#: ATmega328P flash and SRAM [bytes]
AVR_MEMORY = (32 * 1024, 2 * 1024)
#: Debian packages that provide the tools (``.ci/run`` installs them when missing).
DEBIAN_PACKAGES = ("gcc-avr", "avr-libc", "simavr", "libsimavr-dev", "gcc-arm-none-eabi",
                   "libnewlib-arm-none-eabi", "qemu-system-arm")


def missing_tools(target: str) -> list[str]:
    """The executables ``target`` needs that are not on ``PATH``."""
    t = TARGETS[target]
    return [tool for tool in (t.compiler, t.emulator) if shutil.which(tool) is None]


@dataclass(frozen=True)
class TargetRun:
    """Result of :func:`run_on_target`: ``u (K, m)`` as the target computed it, ``per_step``
    (mean cycles or instructions per ``NAME_step``), ``max_step`` (AVR: the largest; Cortex-M:
    ``None``), ``counts`` (``"cycles"`` or ``"instructions"``), ``us_per_step`` at the
    target's clock, the firmware's ``text``/``data``/``bss`` sizes [bytes]."""

    target: str
    u: np.ndarray
    per_step: float
    max_step: float | None
    counts: str
    us_per_step: float
    sizes: dict
    log: str


# ----------------------------------------------------------------------------- C support
_HARNESS = r"""
/* maglab export harness: run NAME_step on recorded inputs, print u's bits and the counts */
#include <stdint.h>
#include "@PREFIX@.h"
#include "inputs.h"
#define N_U @UPPER@_N_INPUTS

#if defined(__AVR__)
#include <avr/io.h>
#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <avr/sleep.h>
static volatile uint16_t ovf;
ISR(TIMER1_OVF_vect) { ++ovf; }
static void out_char(char ch) { while (!(UCSR0A & (1 << UDRE0))) {} UDR0 = ch; }
static void platform_init(void)
{
    UBRR0H = 0; UBRR0L = 0; UCSR0A = (1 << U2X0);
    UCSR0B = (1 << TXEN0); UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    TCCR1A = 0; TCCR1B = (1 << CS10); TIMSK1 = (1 << TOIE1); sei();
}
static uint32_t now(void)
{
    uint16_t hi, lo; uint8_t s = SREG; cli();
    lo = TCNT1; hi = ovf;
    if ((TIFR1 & (1 << TOV1)) && lo < 0x8000u) ++hi;
    SREG = s;
    return ((uint32_t)hi << 16) | lo;
}
static void platform_exit(void) { while (!(UCSR0A & (1 << TXC0))) {} cli(); sleep_cpu(); }
#define RD(x) pgm_read_float(&(x))
#define INPUT_ATTR PROGMEM
#else
/* Cortex-M on qemu mps2: SysTick on the processor clock, output by semihosting */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
static int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}
static void out_char(char ch) { semihost(0x03, &ch); }
#define ICSR (*(volatile uint32_t *)0xE000ED04u)
static volatile uint32_t wraps;  /* SysTick reloads: a run may exceed its 24 bits */
void SysTick_Handler(void) { ++wraps; }
static void platform_init(void)  /* the FPU: enabled by the startup's Reset_Handler */
{
    SYST_RVR = 0x00FFFFFFu; SYST_CVR = 0; SYST_CSR = 7u; /* processor clock, interrupt, on */
}
static uint32_t now(void)  /* counts up: 2^24 per reload plus the current count */
{
    uint32_t w, v;
    do { w = wraps; v = SYST_CVR; } while (w != wraps);
    if ((ICSR & (1u << 26)) && v > 0x00800000u) ++w;  /* reloaded, handler not yet run */
    return (w << 24) + (0x00FFFFFFu - v);
}
static void platform_exit(void)
{
    semihost(0x18, (void *)0x20026u); /* SYS_EXIT, ADP_Stopped_ApplicationExit (AArch32) */
    for (;;) {}
}
#define RD(x) (x)
#define INPUT_ATTR
#endif

static void out_str(const char *s) { while (*s) out_char(*s++); }
static void out_hex(uint32_t v, int digits)
{
    static const char hex[] = "0123456789abcdef";
    for (int i = digits - 1; i >= 0; --i) out_char(hex[(v >> (4 * i)) & 0xFu]);
}
static void out_u32(uint32_t v) { out_hex(v, 8); }

static const @T@ Y_IN[K_STEPS][N_Y] INPUT_ATTR = Y_DATA;
static const @T@ R_IN[K_STEPS] INPUT_ATTR = R_DATA;
static @T@ U_OUT[K_STEPS][N_U];

int main(void)
{
    platform_init();
    @PREFIX@_t c;
    @PREFIX@_init(&c);
    @T@ y[N_Y];
    uint32_t total = 0, worst = 0;
    for (int k = 0; k < K_STEPS; ++k) {
        for (int i = 0; i < N_Y; ++i) y[i] = RD(Y_IN[k][i]);
        const @T@ r = RD(R_IN[k]);
#if defined(__AVR__)
        const uint32_t t0 = now();
        @PREFIX@_step(&c, y, r, U_OUT[k]);
        const uint32_t d = now() - t0;
        total += d; if (d > worst) worst = d;
#else
        @PREFIX@_step(&c, y, r, U_OUT[k]);
#endif
    }
#if !defined(__AVR__)
    /* the timed block: the same steps again from init, no loads in between but the inputs */
    @PREFIX@_init(&c);
    const uint32_t t0 = now();
    for (int k = 0; k < K_STEPS; ++k) {
        for (int i = 0; i < N_Y; ++i) y[i] = Y_IN[k][i];
        @PREFIX@_step(&c, y, R_IN[k], U_OUT[k]);
    }
    total = now() - t0;
    const uint32_t t1 = now();
    for (int k = 0; k < K_STEPS; ++k) {  /* the loop without the step, to subtract */
        for (int i = 0; i < N_Y; ++i) y[i] = Y_IN[k][i];
        __asm__ volatile("" ::: "memory");
    }
    worst = now() - t1;
#endif
    for (int k = 0; k < K_STEPS; ++k) {
        out_str("u");
        for (int q = 0; q < N_U; ++q) {
            out_char(' ');
#if @DOUBLE@
            union { double d; uint32_t w[2]; } b; b.d = U_OUT[k][q];
            out_u32(b.w[1]); out_u32(b.w[0]);
#else
            union { float f; uint32_t w; } b; b.f = U_OUT[k][q];
            out_u32(b.w);
#endif
        }
        out_char('\n');
    }
    out_str("counts "); out_u32(total); out_char(' '); out_u32(worst); out_char('\n');
    out_str("done\n");
    platform_exit();
    return 0;
}
"""

_STARTUP = r"""
/* minimal Cortex-M startup for qemu mps2: vector table, .data/.bss, main */
#include <stdint.h>
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* CPACR: enable CP10/CP11 (the FPU) first: main's own code may use VFP registers before
       it calls anything (a small MPC run did: a NOCP UsageFault, then a hang) */
    *(volatile uint32_t *)0xE000ED88u |= (0xFu << 20);
    __asm__ volatile("dsb\n isb");
#endif
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss; ) *dst++ = 0u;
    main();
    for (;;) {}
}
void Default_Handler(void) { for (;;) {} }
void SysTick_Handler(void);  /* the harness's: counts the 24-bit timer's reloads */
__attribute__((section(".isr_vector"), used))
void (*const vectors[16])(void) = {
    (void (*)(void))&_estack, Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler,
    Default_Handler, 0, Default_Handler, SysTick_Handler,
};
"""

_LINKER = r"""
MEMORY { FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
         RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 4M }
_estack = ORIGIN(RAM) + LENGTH(RAM);
SECTIONS {
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { _sbss = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; } > RAM
  /* newlib's _sbrk: DAQP's library links malloc (its own setup entry points); an export
     never calls it (NAME_init wires DAQP's workspace to static arrays) */
  PROVIDE(end = _ebss);
}
"""


def _inputs_header(Y, R, scalar: str) -> str:
    fmt = (lambda v: f"{float(np.float32(v)):.9g}f") if scalar == "float" else repr
    rows = ",\n".join("{" + ", ".join(fmt(float(v)) for v in row) + "}" for row in Y)
    return (f"#define K_STEPS {len(R)}\n#define N_Y {Y.shape[1]}\n"
            f"#define Y_DATA {{\\\n{rows.replace(chr(10), chr(92) + chr(10))}}}\n"
            f"#define R_DATA {{{', '.join(fmt(float(v)) for v in R)}}}\n")


def _parse(text: str, m: int, double: bool):
    rows, counts = [], None
    for line in text.splitlines():
        if line.startswith("u "):
            words = re.findall(r"[0-9a-f]{8,16}", line[2:])  # simavr appends a '.'

            if double:
                vals = [struct.unpack(">d", bytes.fromhex(w))[0] for w in words]
            else:
                vals = [struct.unpack(">f", bytes.fromhex(w))[0] for w in words]
            rows.append(vals)
        elif line.startswith("counts "):
            a, b = re.findall(r"[0-9a-f]{8}", line[7:])[:2]
            counts = (int(a, 16), int(b, 16))
    return np.array(rows, dtype=float).reshape(-1, m), counts


def _run(cmd, *, timeout, what):
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        raise MaglabError(f"{what}: timed out after {timeout} s") from exc
    if proc.returncode != 0:
        raise MaglabError(f"{what} failed ({proc.returncode}): {proc.stderr.strip()[:3000]}")
    return proc


def _sizes(elf: Path, tool: str) -> dict:
    proc = subprocess.run([tool, str(elf)], capture_output=True, text=True)
    nums = proc.stdout.splitlines()[1].split()[:3] if proc.returncode == 0 else ["0"] * 3
    return dict(zip(("text", "data", "bss"), map(int, nums), strict=True))


def run_on_target(export, Y, R, *, target: str, work_dir=None, timeout: float = 120.0,
                  extra_cflags=()) -> TargetRun:
    """Cross-compile ``export`` with the harness for ``target``, run it on ``Y (K, p)`` and
    ``R (K,)`` in the emulator and return the target's commands and counts."""
    if target not in TARGETS:
        raise ParameterError(f"unknown target {target!r}; allowed: {', '.join(TARGETS)}")
    double = not export.float32
    if target == "avr" and double:
        raise ParameterError("target avr: avr-gcc's double is 32 bits; export with float32")
    missing = missing_tools(target)
    if missing:
        raise MaglabError(f"target {target}: {', '.join(missing)} not installed (Debian: "
                          f"apt-get install {' '.join(DEBIAN_PACKAGES)})")
    t = TARGETS[target]
    work = Path(work_dir) if work_dir is not None else Path(tempfile.mkdtemp(prefix="maglab-t-"))
    if target == "avr" and "static_scalars" in export.info:
        flash, ram = AVR_MEMORY  # avr-gcc: float 4 B, int 2 B; const tables live in RAM
        need = 4 * export.info["static_scalars"] + 2 * export.info["static_ints"]
        if need > ram:
            raise ParameterError(
                f"target avr: the {export.kind} export with DAQP's library does not fit the "
                f"ATmega328P ({flash} B flash, {ram} B RAM): DAQP's workspace and the QP's "
                f"tables alone take {need} B of RAM (and DAQP's objects ~130 KB of code on "
                "it); run it on cortex-m3 / cortex-m4")
    export.write(work)
    Y = np.asarray(Y, dtype=float).reshape(len(R), -1)
    scalar = "double" if double else "float"
    (work / "inputs.h").write_text(_inputs_header(Y, R, scalar))
    harness = (_HARNESS.replace("@PREFIX@", export.prefix).replace("@T@", scalar)
               .replace("@UPPER@", export.prefix.upper())
               .replace("@DOUBLE@", "1" if double else "0"))
    (work / "harness.c").write_text(harness)
    elf = work / f"{export.prefix}-{target}.elf"
    from maglab.export.host import build_flags, library_objects

    flags = [f for f in build_flags(export) if f != "-O2"] + list(t.cflags) + list(extra_cflags)
    incs = [f"-I{work}"] + [f"-I{work / d}" for d in export.include_dirs]
    defs = [f"-D{d}" for d in export.defines]
    sections = ["-ffunction-sections", "-fdata-sections"]
    objs = library_objects(export, work, t.compiler, [*flags, *sections, *incs, *defs])
    srcs = [str(work / s) for s in export.sources if s not in export.library_sources]
    srcs += [str(work / "harness.c")] + [str(o) for o in objs]
    if target == "avr":
        cmd = [t.compiler, *flags, *incs, *defs, *srcs, "-o", str(elf), "-lm"]
        if export.library_sources:  # DAQP's unused entry points out of the 32 KiB of flash
            cmd[1:1] = [*sections, "-Wl,--gc-sections"]
    else:
        (work / "startup.c").write_text(_STARTUP)
        (work / "mps2.ld").write_text(_LINKER)
        cmd = [t.compiler, *flags, *incs, *defs, *srcs, str(work / "startup.c"),
               "-T", str(work / "mps2.ld"), "-nostartfiles", "--specs=nano.specs",
               "--specs=nosys.specs", "-Wl,--gc-sections", "-ffunction-sections",
               "-fdata-sections", "-o", str(elf), "-lm"]
    _run(cmd, timeout=300, what=f"{t.compiler} ({target})")
    size_tool = "avr-size" if target == "avr" else "arm-none-eabi-size"
    sizes = _sizes(elf, size_tool)
    if target == "avr":
        proc = _run([t.emulator, "-m", "atmega328p", "-f", "16000000", str(elf)],
                    timeout=timeout, what="simavr")
        text = proc.stdout + proc.stderr
        text = re.sub(r"\x1b\[[0-9;]*m", "", text)
    else:
        proc = _run([t.emulator, "-M", _MACHINE[target], "-nographic", "-monitor", "none",
                     "-serial", "none", "-icount", "shift=0",
                     "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)],
                    timeout=timeout, what=f"qemu {_MACHINE[target]}")
        text = proc.stdout + proc.stderr  # semihosting's console is qemu's stderr
    u, counts = _parse(text, export.n_inputs, double)
    if counts is None or len(u) != len(R):
        raise MaglabError(f"target {target}: the run did not finish (got {len(u)} of {len(R)} "
                          f"commands): {text[-2000:]}")
    K = len(R)
    if target == "avr":
        per_step, max_step = counts[0] / K, float(counts[1])
    else:
        # SysTick at 25 MHz, qemu -icount shift=0: 1 instruction = 1 ns = 1/40 tick
        per_step, max_step = (counts[0] - counts[1]) * 40.0 / K, None
    return TargetRun(target=target, u=u, per_step=per_step, max_step=max_step, counts=t.counts,
                     us_per_step=per_step / t.clock_hz * 1e6, sizes=sizes, log=text[-4000:])


@dataclass(frozen=True)
class Footprint:
    """The export's own memory on ``target`` (its object files, no harness, no libc/libm):
    ``text``, ``data``, ``bss`` [bytes] as ``size`` reports them, ``flash = text + data``
    (initialised data is stored in flash and copied), ``ram = data + bss`` (static), and
    ``step_stack``: the largest stack frame of one of its functions (``-fstack-usage``; the
    step's own frame holds the MPC's QP vectors). AVR: avr-gcc puts ``const`` tables in RAM
    too (no ``PROGMEM`` in a portable export), so its ``data`` is RAM."""

    target: str
    text: int
    data: int
    bss: int
    step_stack: int

    @property
    def flash(self) -> int:
        return self.text + self.data

    @property
    def ram(self) -> int:
        return self.data + self.bss


def footprint(export, *, target: str, work_dir=None) -> Footprint:
    """Compile ``export``'s sources for ``target`` (its flags, ``-ffunction-sections``) and
    sum their sizes; nothing is linked or run."""
    if target not in TARGETS:
        raise ParameterError(f"unknown target {target!r}; allowed: {', '.join(TARGETS)}")
    missing = [tool for tool in (TARGETS[target].compiler,) if shutil.which(tool) is None]
    if missing:
        raise MaglabError(f"target {target}: {missing[0]} not installed")
    from maglab.export.host import build_flags, library_objects

    t = TARGETS[target]
    work = Path(work_dir) if work_dir is not None else Path(tempfile.mkdtemp(prefix="maglab-f-"))
    export.write(work)
    flags = [f for f in build_flags(export) if f != "-O2"] + list(t.cflags)
    incs = [f"-I{work}"] + [f"-I{work / d}" for d in export.include_dirs]
    size_tool = "avr-size" if target == "avr" else "arm-none-eabi-size"
    totals = {"text": 0, "data": 0, "bss": 0}
    stack = 0
    defs = [f"-D{d}" for d in export.defines]
    fp_flags = [*flags, *incs, *defs, "-fstack-usage", "-ffunction-sections", "-fdata-sections"]
    objs = library_objects(export, work, t.compiler, fp_flags)
    for i, src in enumerate(s for s in export.sources if s not in export.library_sources):
        obj = work / f"fp{i}.o"
        _run([t.compiler, *fp_flags, "-c", str(work / src), "-o", str(obj)],
             timeout=300, what=f"{t.compiler} ({target})")
        objs.append(obj)
    for obj in objs:
        for k, v in _sizes(obj, size_tool).items():
            totals[k] += v
        su = obj.with_suffix(".su")
        if su.exists():
            for line in su.read_text().splitlines():
                parts = line.split("\t")
                if len(parts) >= 2 and parts[1].strip().isdigit():
                    stack = max(stack, int(parts[1]))
    return Footprint(target=target, step_stack=stack, **totals)
