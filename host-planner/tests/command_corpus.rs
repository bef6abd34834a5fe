//! The built-in refiner's command grammar against a corpus of commands with their expected
//! readings (`tests/fixtures/commands/corpus.txt`; its header gives the format). Section A was
//! written before the grammar was extended, section B while extending it; the pass rate of each is
//! printed (`CORPUS` lines) with every failure, and the test fails under the floors below.

use host_planner::offline::scene::{ColourName, ShapeName};
use host_planner::refine::command::{parse_command, ObjectRef, ParsedCommand, Qualifier, SpeedWord, StopSide};
use host_planner::task::TurnDirection;

/// Fraction of each section that must read as expected.
const FLOOR: f64 = 0.95;

fn object(spec: &str) -> Result<ObjectRef, String> {
    let w: Vec<&str> = spec.split_whitespace().collect();
    if w.len() < 2 || w.len() > 3 {
        return Err(format!("object \"{spec}\": want COLOUR SHAPE [QUALIFIER]"));
    }
    let colour = match w[0] {
        "*" => None,
        c => Some(ColourName::parse(c).ok_or(format!("unknown colour {c}"))?),
    };
    let shape = match w[1] {
        "*" => None,
        s => Some(ShapeName::parse(s).ok_or(format!("unknown shape {s}"))?),
    };
    let qualifier = match w.get(2) {
        None => None,
        Some(&"near") => Some(Qualifier::Near),
        Some(&"far") => Some(Qualifier::Far),
        Some(q) => Some(Qualifier::parse(q).ok_or(format!("unknown qualifier {q}"))?),
    };
    Ok(ObjectRef { colour, shape, qualifier })
}

fn expected(spec: &str) -> Result<(ParsedCommand, bool), String> {
    let mut p = parse_command("");
    let mut reject = false;
    for field in spec.split(';').map(str::trim).filter(|f| !f.is_empty()) {
        let (k, v) = field.split_once('=').map_or((field, ""), |(k, v)| (k.trim(), v.trim()));
        match k {
            "target" => p.target = Some(object(v)?),
            "avoid" if v == "all" => p.avoid_all = true,
            "avoid" => p.avoid = v.split('+').map(object).collect::<Result<_, _>>()?,
            "between" => p.between = v.split('+').map(object).collect::<Result<_, _>>()?,
            "stop" => {
                p.stop_side = match v {
                    "front" => StopSide::Front,
                    "next" => StopSide::Beside,
                    "behind" => StopSide::Behind,
                    "at" => StopSide::At,
                    o => return Err(format!("unknown stop {o}")),
                }
            }
            "stop_m" => p.stop_m = Some(v.parse().map_err(|e| format!("stop_m: {e}"))?),
            "clearance" => p.clearance_m = Some(v.parse().map_err(|e| format!("clearance: {e}"))?),
            "speed" => {
                p.speed = match v {
                    "slow" => SpeedWord::Slow,
                    "fast" => SpeedWord::Fast,
                    n => SpeedWord::Exact(n.parse().map_err(|e| format!("speed: {e}"))?),
                }
            }
            "turn" => {
                let (side, deg) = v.split_once(':').map_or((v, None), |(s, d)| (s, Some(d)));
                p.turn = Some(match side {
                    "left" => TurnDirection::Left,
                    "right" => TurnDirection::Right,
                    o => return Err(format!("unknown turn {o}")),
                });
                p.turn_deg = deg.map(str::parse).transpose().map_err(|e| format!("turn: {e}"))?;
            }
            "follow" => p.follow = true,
            "home" => p.home = true,
            "reject" => reject = true,
            o => return Err(format!("unknown field {o}")),
        }
    }
    Ok((p, reject))
}

/// The differences that matter (unknown nouns are diagnostics, not part of the reading).
fn differences(got: &ParsedCommand, want: &ParsedCommand, reject: bool) -> Vec<String> {
    if reject {
        return if got.is_navigation() { vec![format!("should be refused, read as: {}", got.understood())] } else { vec![] };
    }
    let mut d = Vec::new();
    let mut check = |name: &str, same: bool, g: String, w: String| {
        if !same {
            d.push(format!("{name}: got {g}, want {w}"));
        }
    };
    check("target", got.target == want.target, format!("{:?}", got.target), format!("{:?}", want.target));
    check("avoid", got.avoid == want.avoid, format!("{:?}", got.avoid), format!("{:?}", want.avoid));
    check("avoid_all", got.avoid_all == want.avoid_all, got.avoid_all.to_string(), want.avoid_all.to_string());
    check("between", got.between == want.between, format!("{:?}", got.between), format!("{:?}", want.between));
    check("stop", got.stop_side == want.stop_side, format!("{:?}", got.stop_side), format!("{:?}", want.stop_side));
    check("stop_m", got.stop_m == want.stop_m, format!("{:?}", got.stop_m), format!("{:?}", want.stop_m));
    check("clearance", got.clearance_m == want.clearance_m, format!("{:?}", got.clearance_m), format!("{:?}", want.clearance_m));
    check("speed", got.speed == want.speed, format!("{:?}", got.speed), format!("{:?}", want.speed));
    check("turn", got.turn == want.turn, format!("{:?}", got.turn), format!("{:?}", want.turn));
    if want.turn_deg.is_some() {
        check("turn_deg", got.turn_deg == want.turn_deg, format!("{:?}", got.turn_deg), format!("{:?}", want.turn_deg));
    }
    check("follow", got.follow == want.follow, got.follow.to_string(), want.follow.to_string());
    check("home", got.home == want.home, got.home.to_string(), want.home.to_string());
    d
}

#[test]
fn the_command_corpus_reads_as_expected() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/commands/corpus.txt");
    let text = std::fs::read_to_string(path).unwrap();
    // section -> (passed, total, failures)
    let mut results: Vec<(String, usize, usize, Vec<String>)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if let Some(s) = line.strip_prefix("## ") {
            results.push((s.trim().to_string(), 0, 0, Vec::new()));
            continue;
        }
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let (command, spec) = line.split_once("=>").unwrap_or_else(|| panic!("{path}:{}: no `=>`", n + 1));
        let (want, reject) = expected(spec).unwrap_or_else(|e| panic!("{path}:{}: {e}", n + 1));
        let got = parse_command(command.trim());
        let d = differences(&got, &want, reject);
        let entry = results.last_mut().unwrap_or_else(|| panic!("{path}: a command before the first `## ` section"));
        entry.2 += 1;
        if d.is_empty() {
            entry.1 += 1;
        } else {
            entry.3.push(format!("  {}:{}: \"{}\": {}", path.rsplit('/').next().unwrap_or(path), n + 1, command.trim(), d.join("; ")));
        }
    }
    let total: usize = results.iter().map(|r| r.2).sum();
    let mut low = Vec::new();
    for (name, passed, n, failures) in &results {
        let rate = *passed as f64 / (*n).max(1) as f64;
        println!("CORPUS section {name}: {passed}/{n} read as expected ({:.1} %)", 100.0 * rate);
        for f in failures {
            println!("{f}");
        }
        if rate < FLOOR {
            low.push(format!("section {name}: {passed}/{n}"));
        }
    }
    assert!(total >= 150, "the corpus has {total} commands; want at least 150");
    assert!(low.is_empty(), "under the {:.0} % floor: {}", 100.0 * FLOOR, low.join(", "));
}
