//! Issue 13, item 3: in steady state the control side of a tick allocates nothing on the
//! heap — the sensors, the agents (every block of the paper's controllers), the bus, the
//! actuation and the human's force. A counting global allocator counts every allocation the
//! tick thread makes while `comanip::sim::phase_now()` is one of those phases (not the truth
//! comparison and the report, which are the recording's, nor the physics step); counting is
//! deterministic, not a timing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use comanip::sim::Phase;

mod common;

struct Counting;

/// `COMANIP_ALLOC_TRACE` set: print where each counted allocation came from.
static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

thread_local! {
    /// Allocations (alloc, alloc_zeroed and realloc) made by this thread while `COUNTING`.
    static COUNT: Cell<u64> = const { Cell::new(0) };
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

/// The phases counted: the control side of the tick.
fn counted(phase: Option<Phase>) -> bool {
    matches!(
        phase,
        Some(Phase::Sense | Phase::Agents | Phase::Bus | Phase::Actuate | Phase::Human)
    )
}

fn note() {
    // `try_with`: the thread's locals may already be gone while it exits.
    let _ = COUNTING.try_with(|on| {
        if on.get() && counted(comanip::sim::phase_now()) {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            if TRACE.load(std::sync::atomic::Ordering::Relaxed) {
                // Where it came from (to find a new allocation): the backtrace allocates, so
                // count nothing while it is taken and printed.
                on.set(false);
                let trace = std::backtrace::Backtrace::force_capture().to_string();
                let ours: Vec<&str> = trace
                    .lines()
                    .filter(|l| l.contains("comanip::") && !l.contains("allocations::"))
                    .take(4)
                    .collect();
                eprintln!("allocation at {}", ours.join(" <- "));
                on.set(true);
            }
        }
    });
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Allocations in the counted phases in each of `ticks` ticks.
fn allocations_per_tick(sim: &mut comanip::sim::Simulation, ticks: usize) -> Vec<u64> {
    (0..ticks)
        .map(|_| {
            COUNT.with(|c| c.set(0));
            COUNTING.with(|on| on.set(true));
            sim.tick().expect("the paper's scene ticks");
            COUNTING.with(|on| on.set(false));
            COUNT.with(|c| c.get())
        })
        .collect()
}

fn assert_allocation_free(overrides: &[&str], warm_up: usize) {
    TRACE.store(
        std::env::var_os("COMANIP_ALLOC_TRACE").is_some(),
        std::sync::atomic::Ordering::Relaxed,
    );
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let scene = comanip::scene::Scene::load(&common::repo().join("scenes/paper.toml"), &o)
        .expect("the paper's scene loads");
    let mut sim = comanip::sim::Simulation::new(&scene, false).expect("the paper's scene builds");
    let warm = allocations_per_tick(&mut sim, warm_up);
    let counted = allocations_per_tick(&mut sim, 1000);
    let total: u64 = counted.iter().sum();
    let worst = counted.iter().enumerate().max_by_key(|(_, n)| **n);
    println!(
        "{overrides:?}: warm-up ({warm_up} ticks) {} allocations, first tick {}; then 1000 ticks: \
         {total} allocations (expected 0), worst tick {worst:?}",
        warm.iter().sum::<u64>(),
        warm.first().copied().unwrap_or(0),
    );
    // The counter is live: the first ticks allocate (the workspaces' first fill, rapier's
    // lists), so a phase marker that stopped marking would fail here, not pass vacuously.
    assert!(
        warm.iter().sum::<u64>() > 0,
        "no allocation counted even while warming up"
    );
    assert_eq!(
        total, 0,
        "allocations on the control side of the tick in steady state"
    );
}

/// The paper's scene after its confidence time (t_c ≈ 0.26 s): the LQT runs, every robot runs
/// the wrench observer and the adaptive law, the followers the relay.
#[test]
fn the_papers_control_side_allocates_nothing_in_steady_state() {
    assert_allocation_free(&[], 1000);
}

/// The same with the paper's finite-time trajectory observer (39) on the followers, a delayed
/// and lossy graph, and the analytic engine.
#[test]
fn the_finite_time_observer_delays_and_the_analytic_engine_allocate_nothing_either() {
    assert_allocation_free(
        &[
            "gains.follower_observer=\"finite_time\"",
            "graph.delay_ticks=2",
            "graph.loss_probability=0.1",
            "physics.engine=\"analytic\"",
        ],
        1000,
    );
}
