//! The catch-up benchmark unit does what it claims: with the largest horizon, every 9th cycle
//! steps 9 samples, every reading is accepted and none is lost, and the node assists.

use orthosis_bench::targets::{Inputs, NodeCatchUpUnit, Unit};
use orthosis_bench::trajectory::TrajectoryOptions;
use orthosis_estimator::node::MAX_STEPS_PER_CYCLE;
use orthosis_estimator::wire::EstimatorState;

#[test]
fn every_group_steps_its_nine_samples_in_its_last_cycle() {
    let mut unit = NodeCatchUpUnit::new(Inputs::new(&TrajectoryOptions::default()));
    let groups = 600; // 5400 cycles: past the start-up, more than one period
    for k in 0..groups {
        let x = unit.input(k);
        assert!(unit.run(&x).is_finite());
    }
    let node = unit.node();
    let counts = node.sample_counts();
    let cycles = (groups * NodeCatchUpUnit::GROUP) as u64;
    assert_eq!(counts.stepped, cycles);
    assert_eq!(counts.lost, 0);
    assert_eq!(node.stepped_samples().count(), MAX_STEPS_PER_CYCLE);
    assert_eq!(
        node.verdict_counts()[0] as u64,
        3 * cycles,
        "every frame accepted"
    );
    assert_eq!(node.supervisor().state(), EstimatorState::Assist);
}
