//! The per-step hot loop allocates nothing: once a tape has seen an episode, a forward pass,
//! the action records and the backward pass of the same episode make no heap allocation.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use feedtta::policy::agent::Agent;
use feedtta::policy::{Model, ModelConfig, StepObs, Tape};
use feedtta::sim::{Action, DEFAULT_STEP_CAP, Sim};
use feedtta::world::{Split, World};
use rand::SeedableRng;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn a_warm_tape_runs_forward_and_backward_without_allocating() {
    let world = World::from_spec("synth:7").unwrap();
    let model = Model::new(ModelConfig::default()).unwrap();
    let params = model.init_params(&mut rand_chacha::ChaCha8Rng::seed_from_u64(0));
    let ep = &world.episodes(Split::ValUnseen)[0];
    let scene = &world.scenes[ep.scene];
    // The observations of the expert path, built beforehand (the simulator may allocate).
    let mut agent = Agent::new(model.clone(), world.lexicon.clone(), DEFAULT_STEP_CAP);
    let mut tokens = Vec::new();
    agent.encoders.instruction(&ep.instructions[0], &mut tokens);
    let mut sim = Sim::new(scene, ep.start(), ep.heading, DEFAULT_STEP_CAP).unwrap();
    let mut steps: Vec<(StepObs, usize)> = Vec::new();
    for &next in &ep.path[1..] {
        let mut obs = StepObs::default();
        agent
            .encoders
            .observe(scene, &sim.observe(), sim.path(), &mut obs);
        let a = sim
            .candidates()
            .iter()
            .position(|c| c.viewpoint == next)
            .unwrap();
        steps.push((obs, a));
        sim.step(Action::Move(a)).unwrap();
    }
    let mut last = StepObs::default();
    agent
        .encoders
        .observe(scene, &sim.observe(), sim.path(), &mut last);
    let stop = last.num_options() - 1;
    steps.push((last.clone(), stop));
    let mut tape: Tape<f32> = Tape::default();
    let mut grads = vec![0f32; model.num_params()];
    let run = |tape: &mut Tape<f32>, grads: &mut [f32]| {
        model.begin(&params, &tokens, tape);
        for (obs, a) in &steps {
            model.step(&params, obs, tape);
            model.act(&params, *a, tape);
        }
        model.ground(&params, &last, tape);
        tape.zero_loss_grads();
        for x in tape.dlogits.iter_mut() {
            *x = 0.1;
        }
        model.backward(&params, tape, grads, true);
    };
    run(&mut tape, &mut grads);
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    run(&mut tape, &mut grads);
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "{} allocations in a warm episode",
        after - before
    );
}
