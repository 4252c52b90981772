//! A stiff contact approached with too little damping loses contact (bounces); with enough
//! damping it does not. The admittance law `M v' + D v = f` runs in the test (M = 5 kg).

mod common;

use comanip_sim::{Scenario, Sim};

/// Runs `scenario` under the test's admittance law; returns (contact losses after the first
/// touch, peak contact force, final contact force).
fn approach(scenario: &Scenario, damping: f64, seconds: f64) -> (usize, f64, f64) {
    let mut sim = Sim::new(scenario.clone()).expect("sim");
    let mut adm = common::Admittance::new(scenario, sim.initial_command(), 5.0, damping);
    let mut cmd = sim.initial_command();
    let mut touched = false;
    let mut was_in_contact = false;
    let mut losses = 0;
    let mut peak: f64 = 0.0;
    let mut last = 0.0;
    for _ in 0..(seconds * 1000.0) as usize {
        let out = sim.step(&cmd);
        cmd = adm.update(&out);
        let c = out.truth.in_contact;
        if c {
            touched = true;
        }
        if touched && was_in_contact && !c {
            losses += 1;
        }
        was_in_contact = c;
        peak = peak.max(out.truth.contact_force[2]);
        last = out.truth.contact_force[2];
    }
    assert!(touched, "the person must bring the tool into contact");
    (losses, peak, last)
}

#[test]
fn stiff_contact_bounces_with_low_damping_only() {
    let stiff = Scenario::builtin("contact-stiff").expect("builtin");
    let (losses_low, peak_low, _) = approach(&stiff, 500.0, 6.0);
    let (losses_high, peak_high, last_high) = approach(&stiff, 4000.0, 12.0);
    println!(
        "126 N/mm: D = 500 -> {losses_low} contact losses, peak {peak_low:.1} N; \
         D = 4000 -> {losses_high} losses, peak {peak_high:.1} N, final {last_high:.1} N"
    );
    assert!(losses_low >= 3, "low damping must bounce: {losses_low} losses");
    assert_eq!(losses_high, 0, "enough damping keeps contact");
    assert!(
        last_high > 5.0,
        "the person presses on the surface: {last_high} N"
    );

    // The soft environment is stable even with the low damping.
    let soft = Scenario::builtin("contact-soft").expect("builtin");
    let (losses_soft, peak_soft, _) = approach(&soft, 500.0, 6.0);
    println!("45 N/mm: D = 500 -> {losses_soft} losses, peak {peak_soft:.1} N");
    assert_eq!(losses_soft, 0, "45 N/mm is stable at D = 500");
}
