use super::*;

fn settings(text: &str, hysteresis: Option<f64>, pre_ms: u64, post_ms: u64, rearm: u32) -> TriggerSettings {
    TriggerSettings {
        condition: Condition::parse(text).unwrap(),
        hysteresis,
        pretrigger: Duration::from_millis(pre_ms),
        posttrigger: Duration::from_millis(post_ms),
        rearm,
    }
}

/// The captured sample indices and the trigger samples, at 1 kHz.
fn run(s: &TriggerSettings, values: &[f64]) -> (Vec<usize>, Vec<usize>, Vec<usize>) {
    let (captured, fired, fates, _) = run_lost(s, values, None);
    (captured, fired, fates)
}

/// [`run`] with the link lost before sample `lost`; also the trigger after the last sample.
fn run_lost(
    s: &TriggerSettings,
    values: &[f64],
    lost: Option<usize>,
) -> (Vec<usize>, Vec<usize>, Vec<usize>, Trigger<usize>) {
    let mut t = Trigger::new(s, 1000.0);
    let (mut captured, mut fates, mut fired) = (Vec::new(), Vec::new(), Vec::new());
    for (i, &v) in values.iter().enumerate() {
        if lost == Some(i) {
            t.interrupt(&mut |j, f| {
                assert_eq!(f, Fate::NotCaptured);
                fates.push(j);
            });
        }
        if t.feed(v, i, &mut |j, f| {
            fates.push(j);
            if f == Fate::Captured {
                captured.push(j);
            }
        })
        .is_some()
        {
            fired.push(i);
        }
    }
    t.finish(&mut |j, _| fates.push(j));
    (captured, fired, fates, t)
}

#[test]
fn parses_conditions_and_refuses_bad_ones() {
    let c = Condition::parse("frame_angle_rad > 0.005").unwrap();
    assert_eq!(
        (c.channel.as_str(), c.slope, c.level),
        ("frame_angle_rad", Slope::Rising, 0.005)
    );
    let c = Condition::parse("p1_pa<-3e3").unwrap();
    assert_eq!((c.slope, c.level), (Slope::Falling, -3e3));
    for bad in [
        "", "x", "x = 1", "x >= 1", "> 1", "x > ", "x > one", "x > inf", "a b > 1",
    ] {
        let e = Condition::parse(bad).unwrap_err().to_string();
        assert!(!e.contains('\n') && e.contains("trigger"), "{bad:?}: {e}");
    }
    let e = c.channel_index(["a", "b"].into_iter()).unwrap_err().to_string();
    assert!(e.contains("p1_pa is not a channel of the rig (a, b)"), "{e}");
}

#[test]
fn fires_on_the_first_sample_beyond_with_exact_pre_and_post() {
    // Steps up at 100, 300, 500 (each back down 100 samples later).
    let v: Vec<f64> = (0..700)
        .map(|i| if (i / 100) % 2 == 1 { 1.0 } else { 0.0 })
        .collect();
    let s = settings("x > 0.5", None, 20, 50, 3);
    let (captured, fired, fates) = run(&s, &v);
    assert_eq!(fired, vec![100, 300, 500]);
    let want: Vec<usize> = fired.iter().flat_map(|&t| t - 20..t + 50).collect();
    assert_eq!(captured, want);
    // Every sample comes out once, in order.
    assert_eq!(fates, (0..700).collect::<Vec<_>>());
}

#[test]
fn falling_with_hysteresis_needs_the_signal_back_first() {
    // A falling trigger at 0: armed only at or above +0.2. Dips at 50 (armed: the signal was
    // at 0.3), 150 (not armed: it only came back to 0.1), 250 (armed again).
    let mut v = vec![0.3; 350];
    for (i, x) in v.iter_mut().enumerate() {
        if (50..60).contains(&i) || (150..160).contains(&i) || (250..260).contains(&i) {
            *x = -1.0;
        } else if (60..200).contains(&i) {
            *x = 0.1;
        }
    }
    let s = settings("x < 0", Some(0.2), 10, 20, 5);
    let (_, fired, _) = run(&s, &v);
    assert_eq!(fired, vec![50, 250]);
}

#[test]
fn no_trigger_before_the_pretrigger_is_buffered() {
    // A crossing at 5 with 10 pre-trigger samples asked for: missed (and disarmed); the one at
    // 40 fires.
    let v: Vec<f64> = (0..100)
        .map(|i| if (5..10).contains(&i) || i >= 40 { 1.0 } else { 0.0 })
        .collect();
    let s = settings("x > 0.5", None, 10, 10, 1);
    let (captured, fired, _) = run(&s, &v);
    assert_eq!(fired, vec![40]);
    assert_eq!(captured, (30..50).collect::<Vec<_>>());
}

#[test]
fn bad_settings_are_refused() {
    assert!(settings("x > 1", Some(-1.0), 0, 10, 1).check().is_err());
    assert!(settings("x > 1", None, 0, 0, 1).check().is_err());
    assert!(settings("x > 1", None, 0, 10, 0).check().is_err());
    assert!(settings("x > 1", None, 0, 10, 1).check().is_ok());
    assert_eq!(settings("x > -2", None, 0, 10, 1).hysteresis(), 0.2);
}

#[test]
fn a_lost_link_cuts_the_capture_lets_the_pretrigger_go_and_rearm_waits_for_whole_ones() {
    // Steps up at 100, 300, 500, 700; the link is lost at sample 320, inside capture 2.
    let v: Vec<f64> = (0..900)
        .map(|i| if (i / 100) % 2 == 1 { 1.0 } else { 0.0 })
        .collect();
    let s = settings("x > 0.5", None, 20, 50, 3);
    let (captured, fired, fates, t) = run_lost(&s, &v, Some(320));
    // Capture 2 is cut at 320; three whole ones still come: 100, 500, 700.
    assert_eq!(fired, vec![100, 300, 500, 700]);
    assert_eq!((t.captures(), t.cut()), (4, 1));
    assert!(t.done());
    let mut want: Vec<usize> = (80..150).collect();
    want.extend(280..320);
    want.extend((480..550).chain(680..750));
    assert_eq!(captured, want);
    assert_eq!(fates, (0..900).collect::<Vec<_>>());
}

#[test]
fn a_long_pretrigger_and_a_zero_level_without_hysteresis_are_refused() {
    let e = settings("x > 1", None, 61_000, 10, 1)
        .check()
        .unwrap_err()
        .to_string();
    assert!(e.contains("at most 60 s"), "{e}");
    let e = settings("x > 0", None, 0, 10, 1).check().unwrap_err().to_string();
    assert!(e.contains("needed with a level of 0"), "{e}");
    assert!(settings("x > 0", Some(0.01), 0, 10, 1).check().is_ok());
}
