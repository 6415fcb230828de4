//! `orthosis-bench`: the Rust side of `make bench` and of the callgrind gate.
//!
//! ```text
//! orthosis-bench time [--steps N] [--warmup N] [--out FILE]   every step timed, JSON report
//! orthosis-bench count --target NAME --steps N                 N untimed steps (for callgrind)
//! orthosis-bench golden                                        the golden lines (tests/golden.rs)
//! ```
//! Targets: `bundle`, `ekf`, `svf_id`, `grf`, `node_cycle`, `node_catchup`; `count` also
//! `bundle_model_shear` (see `targets.rs`).
//!
//! Allocations are counted by this binary's global allocator while a unit's timed loop runs.

use std::alloc::{GlobalAlloc, Layout, System};
use std::hint::black_box;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use orthosis_bench::stats::Summary;
use orthosis_bench::targets::{
    BundleModelShearUnit, BundleUnit, EkfUnit, GrfUnit, Inputs, NodeCatchUpUnit, NodeUnit,
    SvfIdUnit, Unit,
};
use orthosis_bench::timer::{ticks, Clock};
use orthosis_bench::trajectory::TrajectoryOptions;
use orthosis_bench::{cpu_model, golden, json_f64, json_string};

/// Counts allocations and reallocations while `COUNTING` is set (the harness is one thread).
struct CountingAllocator;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator; only a counter is added.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller's contract is the same as `System.alloc`'s.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// The timed loop sleeps for [`PAUSE`] (untimed) every this many steps: under a real-time
/// scheduling class (`chrt -f`) a busy loop of seconds would run into the kernel's real-time
/// throttling (`sched_rt_runtime_us`, 95 % of each second), which stops the task for tens of
/// milliseconds; with the pauses the duty cycle stays below it.
const PAUSE_EVERY: usize = 10_000;
/// See [`PAUSE_EVERY`].
const PAUSE: std::time::Duration = std::time::Duration::from_millis(1);

/// A step slower than this (ns) counts as disturbed.
const SLOW_NS: f64 = 2000.0;

/// Result of timing one unit.
struct Timing {
    name: &'static str,
    /// Steps slower than [`SLOW_NS`].
    slow: usize,
    /// `slow` per second of undisturbed stepping (steps x the median step): a rate that is the
    /// same for every unit points at the environment (interrupts, preemption), not at the code.
    slow_per_s: f64,
    summary: Summary,
    mean_untimed_ns: f64,
    allocations: u64,
    steps: usize,
}

/// Warms `unit` up, then times each of `steps` steps, then runs `steps` more untimed steps under
/// one `Instant` for the mean without the per-step clock reads.
fn time_unit<U: Unit>(unit: &mut U, clock: &Clock, warmup: usize, steps: usize) -> Timing {
    let mut acc = 0.0;
    for k in 0..warmup {
        let x = unit.input(k);
        acc += unit.run(&x);
    }
    let mut raw = vec![0_u64; steps];
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    for (i, slot) in raw.iter_mut().enumerate() {
        if i % PAUSE_EVERY == PAUSE_EVERY - 1 {
            std::thread::sleep(PAUSE);
        }
        let x = unit.input(warmup + i);
        let t0 = ticks();
        let y = unit.run(&x);
        let t1 = ticks();
        acc += y;
        *slot = t1.wrapping_sub(t0);
    }
    COUNTING.store(false, Ordering::SeqCst);
    let allocations = ALLOCATIONS.load(Ordering::SeqCst);
    let start = Instant::now();
    for k in 0..steps {
        let x = unit.input(warmup + steps + k);
        acc += unit.run(&x);
    }
    let mean_untimed_ns = start.elapsed().as_nanos() as f64 / steps.max(1) as f64;
    black_box(acc);
    let mut ns: Vec<f64> = raw
        .iter()
        .map(|&t| clock.ns(t.saturating_sub(clock.overhead_ticks)))
        .collect();
    let slow = ns.iter().filter(|&&t| t > SLOW_NS).count();
    let summary = Summary::of(&mut ns);
    // the undisturbed stepping time: steps times the median step
    let nominal_s = ns.len() as f64 * summary.p50 * 1e-9;
    Timing {
        name: U::NAME,
        slow,
        slow_per_s: slow as f64 / nominal_s.max(f64::MIN_POSITIVE),
        summary,
        mean_untimed_ns,
        allocations,
        steps,
    }
}

fn count_unit<U: Unit>(mut unit: U, steps: usize) -> f64 {
    let mut acc = 0.0;
    for k in 0..steps {
        let x = unit.input(k);
        acc += unit.run(&x);
    }
    black_box(acc)
}

struct Args {
    command: String,
    steps: Option<usize>,
    warmup: usize,
    target: String,
    out: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut it = std::env::args().skip(1);
    let command = it.next().ok_or("missing command: time, count or golden")?;
    let mut args = Args {
        command,
        steps: None,
        warmup: 100_000,
        target: "bundle".to_string(),
        out: None,
    };
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--steps" => args.steps = Some(value()?.parse().map_err(|e| format!("--steps: {e}"))?),
            "--warmup" => args.warmup = value()?.parse().map_err(|e| format!("--warmup: {e}"))?,
            "--target" => args.target = value()?,
            "--out" => args.out = Some(value()?),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

fn time_all(args: &Args) -> Result<(), String> {
    let steps = args.steps.unwrap_or(1_000_000);
    let clock = Clock::calibrate();
    let inputs = Inputs::new(&TrajectoryOptions::default());
    let warmup = args.warmup;
    let mut node = NodeUnit::new(inputs.clone());
    let timings = [
        time_unit(&mut BundleUnit::new(inputs.clone()), &clock, warmup, steps),
        time_unit(&mut EkfUnit::new(inputs.clone()), &clock, warmup, steps),
        time_unit(&mut SvfIdUnit::new(inputs.clone()), &clock, warmup, steps),
        time_unit(&mut GrfUnit::new(inputs.clone()), &clock, warmup, steps),
        time_unit(&mut node, &clock, warmup, steps),
        // One step is a group of 9 cycles ending in the worst cycle (9 samples stepped).
        time_unit(
            &mut NodeCatchUpUnit::new(inputs),
            &clock,
            warmup / NodeCatchUpUnit::GROUP,
            steps / NodeCatchUpUnit::GROUP,
        ),
    ];
    // The node must have run its normal path: every frame accepted, assisting, no fault.
    let out = node.cycle_output(warmup + 2 * steps);
    let node_check = format!(
        "{{\"verdicts\": {}, \"mode\": {}, \"state\": {}, \"fault\": {}, \"command_nm\": {}}}",
        json_string(&format!("{:?}", node.verdicts())),
        json_string(&format!("{:?}", out.mode)),
        json_string(&format!("{:?}", out.state)),
        json_string(&format!("{:?}", out.fault)),
        json_f64(out.command_nm)
    );
    eprintln!("node after the run: {node_check}");
    eprintln!(
        "empty timed region: p50 {:.1} ns  p99 {:.1} ns  p99.9 {:.1} ns  max {:.1} ns",
        clock.empty.p50, clock.empty.p99, clock.empty.p999, clock.empty.max
    );
    let mut targets = Vec::new();
    for t in &timings {
        targets.push(format!(
            "{}: {{\"ns\": {}, \"slow_steps_over_2us\": {}, \"slow_steps_per_s\": {}, \"mean_untimed_ns\": {}, \"allocations\": {}, \"allocations_per_step\": {}, \"steps\": {}}}",
            json_string(t.name),
            t.summary.to_json(),
            t.slow,
            json_f64(t.slow_per_s),
            json_f64(t.mean_untimed_ns),
            t.allocations,
            json_f64(t.allocations as f64 / t.steps.max(1) as f64),
            t.steps
        ));
        eprintln!(
            "{:>8}: p50 {:8.1} ns  p99 {:8.1} ns  p99.9 {:8.1} ns  max {:10.1} ns  mean(untimed) {:8.1} ns  allocations {}",
            t.name, t.summary.p50, t.summary.p99, t.summary.p999, t.summary.max, t.mean_untimed_ns, t.allocations
        );
    }
    let json = format!(
        "{{\"cpu\": {}, \"clock\": {{\"source\": {}, \"ns_per_tick\": {}, \"overhead_min_ns\": {}, \"overhead_median_ns\": {}, \"empty_region_ns\": {}}}, \"warmup\": {}, \"steps\": {}, \"node_check\": {}, \"targets\": {{{}}}}}\n",
        json_string(&cpu_model()),
        json_string(clock.source),
        json_f64(clock.ns_per_tick),
        json_f64(clock.ns(clock.overhead_ticks)),
        json_f64(clock.ns(clock.overhead_median_ticks)),
        clock.empty.to_json(),
        args.warmup,
        steps,
        node_check,
        targets.join(", ")
    );
    match &args.out {
        Some(path) => std::fs::write(path, json).map_err(|e| format!("{path}: {e}"))?,
        None => print!("{json}"),
    }
    Ok(())
}

fn count(args: &Args) -> Result<(), String> {
    let steps = args.steps.ok_or("count needs --steps")?;
    let inputs = Inputs::new(&TrajectoryOptions::default());
    let acc = match args.target.as_str() {
        "bundle" => count_unit(BundleUnit::new(inputs), steps),
        "bundle_model_shear" => count_unit(BundleModelShearUnit::new(inputs), steps),
        "ekf" => count_unit(EkfUnit::new(inputs), steps),
        "svf_id" => count_unit(SvfIdUnit::new(inputs), steps),
        "grf" => count_unit(GrfUnit::new(inputs), steps),
        "node_cycle" => count_unit(NodeUnit::new(inputs), steps),
        "node_catchup" => count_unit(NodeCatchUpUnit::new(inputs), steps),
        other => return Err(format!("unknown target {other}")),
    };
    println!("{} steps of {}: checksum {acc:?}", steps, args.target);
    Ok(())
}

fn main() -> ExitCode {
    let result = parse_args().and_then(|args| match args.command.as_str() {
        "time" => time_all(&args),
        "count" => count(&args),
        "golden" => {
            for line in golden::lines() {
                println!("{}", line.to_text());
            }
            Ok(())
        }
        other => Err(format!("unknown command {other}")),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("orthosis-bench: {e}");
            ExitCode::FAILURE
        }
    }
}
