//! The built-in refiner's command grammar: a typed command from what a person types.
//!
//! In: the command text. Out: a [`ParsedCommand`] — no image is needed, so the grammar is tested on
//! its own against a corpus of commands with their expected readings
//! (`host-planner/tests/fixtures/commands/corpus.txt`, run by `tests/command_corpus.rs`).
//!
//! Understood (case-insensitive, punctuation-tolerant; "the", "please", "can you" are ignored):
//!
//! | form | example |
//! |---|---|
//! | go / drive / walk / move / head / navigate / approach / roll / … (straight, forward) to / towards / up to X | "drive forward to the blue box" |
//! | stop at / in front of / next to / beside / behind / on the far side of X | "park beside the green box", "hide behind the red box" |
//! | around / past / avoiding / without touching X … to Z | "walk around the blue box to the red box" |
//! | between X and Y (to Z) | "drive between the two cylinders to the blue box" |
//! | avoid / keep clear of / stay away from X; "the obstacles" (or objects it cannot see, e.g. "the chairs") = every other object | "drive to the blue box, keep clear of the chairs" |
//! | keep N m (cm) clearance / keep at least N m from X | "keep 0.5 m clearance from the green cylinder" |
//! | stop N m (cm) before / in front of / short of X | "stop 30 cm before it" |
//! | slowly / quickly / at N m/s (metres per second) | "at 0.3 m/s" |
//! | turn / curve / keep / bear left or right (by N°) (then …); pass X on the left | "turn right by 30°, then go to the red cylinder" |
//! | come back / return / towards the camera / to me | "come back towards the camera" |
//! | follow X | "follow the red box" |
//!
//! Objects are named by colour (red, orange, yellow, green, cyan, blue, purple, pink and a few
//! synonyms: [`ColourName::parse`]) and/or shape ([`ShapeName::parse`]: box, cube, block, crate;
//! cylinder, post, pillar, barrel, …), or "one"/"object"; lists share a shape ("the red and blue
//! boxes", "the two cylinders"). When several objects fit, a [`Qualifier`] picks one: "the box on
//! the left", "the left blue box" (left and right as seen in the photo), "the nearer / closest
//! cylinder" (nearest the robot), "the farther one", "the big / small one", "the middle one".
//!
//! A text that asks for no motion ("make me a sandwich", "go to the kitchen") is not a navigation
//! command: [`ParsedCommand::is_navigation`] is false, and [`not_understood`] says what was
//! understood and the closest form the grammar knows.

use crate::offline::scene::{ColourName, GroundObject, ShapeName};
pub use crate::task::StopSide;
use crate::task::TurnDirection;

/// Which of several matching objects a command means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qualifier {
    /// "the box on the left", "the leftmost one": largest plan-frame y (left in the photo).
    Left,
    /// "on the right", "rightmost": smallest plan-frame y.
    Right,
    /// "the middle one": the median by plan-frame y.
    Middle,
    /// "the nearer / nearest / closest": nearest the robot.
    Near,
    /// "the farther / farthest": farthest from the robot.
    Far,
    /// "the big / bigger / largest / tall": largest footprint.
    Big,
    /// "the small / smaller / little": smallest footprint.
    Small,
}

impl Qualifier {
    /// Parse a qualifier word.
    pub fn parse(word: &str) -> Option<Self> {
        Some(match word {
            "left" | "leftmost" => Self::Left,
            "right" | "rightmost" => Self::Right,
            "middle" | "center" | "centre" | "central" => Self::Middle,
            "near" | "nearer" | "nearest" | "closer" | "closest" => Self::Near,
            "far" | "farther" | "farthest" | "further" | "furthest" | "distant" => Self::Far,
            "big" | "bigger" | "biggest" | "large" | "larger" | "largest" | "tall" | "taller" | "tallest" | "huge" => Self::Big,
            "small" | "smaller" | "smallest" | "little" | "tiny" | "short" | "shorter" => Self::Small,
            _ => return None,
        })
    }

    /// The phrase used in messages: "on the left", "nearest the robot".
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Left => "on the left",
            Self::Right => "on the right",
            Self::Middle => "in the middle",
            Self::Near => "nearest the robot",
            Self::Far => "farthest from the robot",
            Self::Big => "biggest",
            Self::Small => "smallest",
        }
    }
}

/// How an object is named in a command.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ObjectRef {
    /// Colour word, if any.
    pub colour: Option<ColourName>,
    /// Shape word, if any.
    pub shape: Option<ShapeName>,
    /// Which one, when several match.
    pub qualifier: Option<Qualifier>,
}

impl ObjectRef {
    /// A reference by colour and shape, without a qualifier.
    pub fn new(colour: Option<ColourName>, shape: Option<ShapeName>) -> Self {
        Self { colour, shape, qualifier: None }
    }

    /// "blue box", "blue object", "box", "box on the left".
    pub fn describe(&self) -> String {
        let base = match (self.colour, self.shape) {
            (Some(c), Some(s)) => format!("{} {}", c.as_str(), s.as_str()),
            (Some(c), None) => format!("{} object", c.as_str()),
            (None, Some(s)) => s.as_str().to_string(),
            (None, None) => "object".to_string(),
        };
        match self.qualifier {
            Some(q) => format!("{base} {}", q.as_str()),
            None => base,
        }
    }

    /// Whether an object has this colour and shape (the qualifier is applied by [`select`]).
    pub fn matches(&self, o: &GroundObject) -> bool {
        self.colour.is_none_or(|c| c == o.colour) && self.shape.is_none_or(|s| s == o.shape)
    }
}

/// Why [`select`] found no single object.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SelectError {
    /// Nothing has the colour and shape.
    NotFound,
    /// Several fit and no qualifier picks one: their indices.
    Ambiguous(Vec<usize>),
}

/// The one object of `objects` a reference means: those that [`ObjectRef::matches`], narrowed by
/// its qualifier (left/right as seen in the photo: plan-frame +y is left; near/far from `robot_m`;
/// big/small by footprint radius). Several matches and no qualifier → [`SelectError::Ambiguous`].
pub fn select(r: &ObjectRef, objects: &[GroundObject], robot_m: [f64; 2], exclude: Option<usize>) -> Result<usize, SelectError> {
    let hits: Vec<usize> = (0..objects.len()).filter(|&i| Some(i) != exclude && r.matches(&objects[i])).collect();
    match (hits.len(), r.qualifier) {
        (0, _) => Err(SelectError::NotFound),
        (1, _) => Ok(hits[0]),
        (_, None) => Err(SelectError::Ambiguous(hits)),
        (_, Some(q)) => {
            let key = |i: usize| -> f64 {
                let c = objects[i].footprint.centre();
                match q {
                    Qualifier::Left | Qualifier::Right | Qualifier::Middle => c[1],
                    Qualifier::Near | Qualifier::Far => (c[0] - robot_m[0]).hypot(c[1] - robot_m[1]),
                    Qualifier::Big | Qualifier::Small => objects[i].footprint.bounding_radius_m(),
                }
            };
            let mut sorted = hits;
            sorted.sort_by(|&a, &b| key(a).total_cmp(&key(b)));
            let pick = match q {
                Qualifier::Left | Qualifier::Far | Qualifier::Big => sorted[sorted.len() - 1],
                Qualifier::Right | Qualifier::Near | Qualifier::Small => sorted[0],
                Qualifier::Middle => sorted[sorted.len() / 2],
            };
            Ok(pick)
        }
    }
}

/// Speed words.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedWord {
    /// None given.
    Default,
    /// "slowly", "carefully".
    Slow,
    /// "quickly", "fast".
    Fast,
    /// "at N m/s".
    Exact(f64),
}

/// What a command asks for, before grounding.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedCommand {
    /// The destination, if named.
    pub target: Option<ObjectRef>,
    /// Whether the verb was "follow".
    pub follow: bool,
    /// Objects to keep clear of.
    pub avoid: Vec<ObjectRef>,
    /// "avoid the obstacles / everything" (or objects it cannot see): every object but the target.
    pub avoid_all: bool,
    /// "between X and Y": pass between these (they are kept clear of, too).
    pub between: Vec<ObjectRef>,
    /// Speed.
    pub speed: SpeedWord,
    /// Stop distance, m.
    pub stop_m: Option<f64>,
    /// Where to stop relative to the target.
    pub stop_side: StopSide,
    /// Clearance, m.
    pub clearance_m: Option<f64>,
    /// Turn preference (or, with no target, the motion).
    pub turn: Option<TurnDirection>,
    /// Turn magnitude, degrees.
    pub turn_deg: Option<f64>,
    /// "come back", "towards the camera": drive back towards the camera.
    pub home: bool,
    /// Nouns it could not read as an object ("kitchen", "chairs").
    pub unknown_nouns: Vec<String>,
}

impl ParsedCommand {
    /// Whether it asks for a motion the built-in can ground (a target, a turn, or coming back).
    pub fn is_navigation(&self) -> bool {
        self.target.is_some() || self.turn.is_some() || self.home
    }

    /// What was understood, for messages: "target: blue box; avoid: red box; speed: slow".
    pub fn understood(&self) -> String {
        let mut parts = Vec::new();
        if let Some(t) = &self.target {
            parts.push(format!("{}: {}", if self.follow { "follow" } else { "target" }, t.describe()));
        }
        if self.home {
            parts.push("come back towards the camera".to_string());
        }
        if !self.between.is_empty() {
            parts.push(format!("between: {}", self.between.iter().map(ObjectRef::describe).collect::<Vec<_>>().join(" and ")));
        }
        if self.avoid_all {
            parts.push("avoid: every other object".to_string());
        } else if !self.avoid.is_empty() {
            parts.push(format!("avoid: {}", self.avoid.iter().map(ObjectRef::describe).collect::<Vec<_>>().join(", ")));
        }
        if let Some(t) = self.turn {
            parts.push(match self.turn_deg {
                Some(d) => format!("turn {} {d:.0}°", t.as_str()),
                None => format!("turn {}", t.as_str()),
            });
        }
        match self.speed {
            SpeedWord::Default => {}
            SpeedWord::Slow => parts.push("speed: slow".into()),
            SpeedWord::Fast => parts.push("speed: fast".into()),
            SpeedWord::Exact(v) => parts.push(format!("speed: {v} m/s")),
        }
        if let Some(s) = self.stop_m {
            parts.push(format!("stop {s} m from it"));
        }
        if let Some(c) = self.clearance_m {
            parts.push(format!("clearance {c} m"));
        }
        if !self.unknown_nouns.is_empty() {
            parts.push(format!("not objects it can find: {}", self.unknown_nouns.join(", ")));
        }
        if parts.is_empty() {
            "nothing".to_string()
        } else {
            parts.join("; ")
        }
    }
}

/// The forms [`not_understood`] suggests from.
pub const FORMS: &[&str] = &[
    "drive to the blue box",
    "drive to the blue box, avoiding the red cylinder",
    "walk around the red box to the blue box",
    "drive between the red box and the green box to the blue cylinder",
    "stop next to the blue box",
    "go behind the blue box",
    "stop 0.3 m in front of the blue box",
    "go to the box on the left",
    "turn left 90 degrees",
    "come back towards the camera",
    "follow the red box",
    "drive slowly to the blue box",
];

/// The message for a command that is not a navigation command: what was understood, and the
/// closest form the grammar knows (by shared words).
pub fn not_understood(command: &str, parsed: &ParsedCommand) -> String {
    let words: Vec<String> = tokenize(command);
    let score = |form: &str| -> usize { form.split(' ').filter(|w| !matches!(*w, "the" | "to" | "a")).filter(|w| words.iter().any(|t| t == w)).count() };
    let closest = FORMS.iter().copied().max_by_key(|f| score(f)).unwrap_or(FORMS[0]);
    let why = if parsed.unknown_nouns.is_empty() {
        "it names no destination, turn or return the built-in refiner understands".to_string()
    } else {
        format!(
            "\"{}\" is not an object the built-in refiner can find (it finds coloured boxes and cylinders and the robot)",
            parsed.unknown_nouns.join("\", \"")
        )
    };
    format!("the command \"{}\" is not understood: {why}; understood: {}; the closest form it knows: \"{closest}\"", command.trim(), parsed.understood())
}

const MOTION_VERBS: &[&str] = &[
    "go", "going", "drive", "driving", "navigate", "move", "moving", "walk", "walking", "head", "heading", "proceed", "travel",
    "approach", "reach", "get", "come", "coming", "run", "trot", "roll", "return", "returning", "continue", "hide", "steer", "squeeze",
];
const AVOID_WORDS: &[&str] =
    &["avoid", "avoiding", "pass", "dodge", "dodging", "around", "past", "passing", "bypass", "circumvent", "evade", "evading", "skirt", "skirting"];
const STOP_WORDS: &[&str] = &["stop", "stopping", "halt", "park", "parking", "wait", "end", "finish"];
const TURN_VERBS: &[&str] = &["turn", "turning", "curve", "curving", "keep", "keeping", "bear", "veer", "veering", "swing", "swerve", "rotate", "go", "head"];
const ALL_WORDS: &[&str] = &["obstacles", "obstacle", "everything", "objects", "things", "others", "rest", "anything"];
const GENERIC_NOUNS: &[&str] = &["object", "objects", "one", "ones", "thing", "things", "target", "goal", "marker", "item", "items"];
const HOME_WORDS: &[&str] = &["camera", "me", "us", "here", "photographer", "viewer", "start", "user"];
const ARTICLES: &[&str] = &["the", "a", "an", "that", "this", "those", "these", "your", "my"];
/// Words after an article that are not nouns of objects (so not "unknown objects").
const NOT_NOUNS: &[&str] = &[
    "way", "same", "left", "right", "side", "front", "back", "end", "middle", "other", "least", "most", "distance", "speed", "robot",
    "floor", "ground", "path", "route", "corner", "edge", "two", "both", "first", "second", "next",
];
const NUMBERS: &[(&str, usize)] = &[("two", 2), ("both", 2), ("three", 3)];

fn tokenize(command: &str) -> Vec<String> {
    let mut s = String::with_capacity(command.len() + 16);
    for ch in command.to_lowercase().chars() {
        match ch {
            ',' | ';' | '!' | '?' | ':' => s.push_str(" , "),
            '.' => s.push('.'),
            '°' => s.push_str(" deg "),
            '\'' | '’' => {}
            c if c.is_alphanumeric() || c == '/' || c == '-' => s.push(c),
            _ => s.push(' '),
        }
    }
    let mut out = Vec::new();
    for t in s.split_whitespace() {
        let t = t.trim_end_matches('.');
        if t.is_empty() {
            out.push(",".to_string());
            continue;
        }
        // Split "0.5m", "30cm", "0.4m/s", "30deg".
        let digits: String = t.chars().take_while(|c| c.is_ascii_digit() || *c == '.').collect();
        if !digits.is_empty() && digits.len() < t.len() && digits.parse::<f64>().is_ok() {
            out.push(digits.clone());
            out.push(t[digits.len()..].to_string());
        } else {
            out.push(t.to_string());
        }
    }
    out
}

fn unit_scale(unit: &str) -> Option<f64> {
    match unit {
        "m" | "meter" | "meters" | "metre" | "metres" => Some(1.0),
        "cm" | "centimeter" | "centimeters" | "centimetre" | "centimetres" => Some(0.01),
        "mm" => Some(0.001),
        _ => None,
    }
}

/// An object phrase at `t[i..]`: `[qualifier|two] colour (and|or|, colour)* [qualifier] [shape |
/// one] [on the left | in the middle | nearest …]`. Returns the references, the tokens used, and a
/// trailing side ("on the left") kept apart: for a target it picks the object, for an object to
/// pass it says which side to pass on.
struct Phrase {
    refs: Vec<ObjectRef>,
    used: usize,
    trailing: Option<Qualifier>,
}

fn object_phrase(t: &[String], i: usize) -> Option<Phrase> {
    let word = |k: usize| t.get(k).map(String::as_str).unwrap_or("");
    let mut k = i;
    let mut qualifier = None;
    let mut count = 1;
    // Leading qualifiers and numbers ("the two cylinders", "the left blue box").
    loop {
        if let Some(&(_, n)) = NUMBERS.iter().find(|(w, _)| *w == word(k)) {
            count = n;
            k += 1;
        } else if let Some(q) = Qualifier::parse(word(k)) {
            // "far side of" is a place, not a qualifier.
            if word(k + 1) == "side" {
                return None;
            }
            qualifier = Some(q);
            k += 1;
        } else {
            break;
        }
    }
    let mut colours = Vec::new();
    while let Some(c) = ColourName::parse(word(k)) {
        colours.push(c);
        k += 1;
        let joiner = matches!(word(k), "and" | "or" | "," | "&");
        let next_is_colour = ColourName::parse(word(k + 1)).is_some() || (ARTICLES.contains(&word(k + 1)) && ColourName::parse(word(k + 2)).is_some());
        if joiner && next_is_colour {
            k += 1;
            if ARTICLES.contains(&word(k)) {
                k += 1;
            }
        } else {
            break;
        }
    }
    if qualifier.is_none()
        && let Some(q) = Qualifier::parse(word(k))
        && !colours.is_empty()
        && (ShapeName::parse(word(k + 1)).is_some() || GENERIC_NOUNS.contains(&word(k + 1)))
    {
        qualifier = Some(q);
        k += 1;
    }
    let mut shape = None;
    // "can you …": a verb, not a can.
    let modal_can = matches!(word(k), "can" | "cans") && colours.is_empty() && qualifier.is_none() && !ARTICLES.contains(&word(i.wrapping_sub(1)));
    if modal_can {
        return None;
    }
    if let Some(s) = ShapeName::parse(word(k)) {
        shape = Some(s);
        k += 1;
    } else if GENERIC_NOUNS.contains(&word(k)) && (!colours.is_empty() || qualifier.is_some() || has_trailing_side(t, k + 1)) {
        k += 1;
    } else if colours.is_empty() {
        return None;
    }
    // Trailing side: "on the left", "on your right", "in the middle", "to the left of it" is not one.
    let mut trailing = None;
    if matches!(word(k), "on" | "in")
        && matches!(word(k + 1), "the" | "your" | "its")
        && let Some(q @ (Qualifier::Left | Qualifier::Right | Qualifier::Middle)) = Qualifier::parse(word(k + 2))
        && word(k + 3) != "of"
    {
        trailing = Some(q);
        k += 3;
        if word(k) == "side" {
            k += 1;
        }
    }
    let mut refs: Vec<ObjectRef> = colours.iter().map(|&c| ObjectRef { colour: Some(c), shape, qualifier }).collect();
    if refs.is_empty() {
        refs = vec![ObjectRef { colour: None, shape, qualifier }; count];
    }
    Some(Phrase { refs, used: k - i, trailing })
}

/// "on the left", "in the middle" at `k`.
fn has_trailing_side(t: &[String], k: usize) -> bool {
    let word = |k: usize| t.get(k).map(String::as_str).unwrap_or("");
    matches!(word(k), "on" | "in")
        && matches!(word(k + 1), "the" | "your" | "its")
        && matches!(Qualifier::parse(word(k + 2)), Some(Qualifier::Left | Qualifier::Right | Qualifier::Middle))
        && word(k + 3) != "of"
}

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    None,
    Target,
    Avoid,
    Between,
}

/// Parse a navigation command (see the module doc for what is understood). Over 120 lines: one
/// left-to-right pass whose cases share the mode and the clause; split when it next grows.
pub fn parse_command(command: &str) -> ParsedCommand {
    let t = tokenize(command);
    let mut p = ParsedCommand {
        target: None,
        follow: false,
        avoid: Vec::new(),
        avoid_all: false,
        between: Vec::new(),
        speed: SpeedWord::Default,
        stop_m: None,
        stop_side: StopSide::Front,
        clearance_m: None,
        turn: None,
        turn_deg: None,
        home: false,
        unknown_nouns: Vec::new(),
    };
    let mut mode = Mode::None;
    let mut clause_start = 0;
    let (mut saw_motion, mut saw_back, mut saw_home_word) = (false, false, false);
    let word = |i: usize| t.get(i).map(String::as_str).unwrap_or("");
    let mut i = 0;
    while i < t.len() {
        let w = word(i);
        if w == "," || w == "then" {
            clause_start = i + 1;
        }
        let clause: Vec<&str> = t.get(clause_start.min(i)..i).unwrap_or_default().iter().map(String::as_str).collect();
        // Numbers with units.
        if let Ok(v) = w.parse::<f64>() {
            let u = word(i + 1);
            if u == "m/s" || (u == "m" && word(i + 2) == "/s") || (unit_scale(u).is_some() && word(i + 2) == "per" && word(i + 3).starts_with("sec")) {
                p.speed = SpeedWord::Exact(v);
                i += if word(i + 2) == "per" { 4 } else { 2 };
                continue;
            }
            if u == "deg" || u == "degrees" || u == "degree" {
                p.turn_deg = Some(v);
                i += 2;
                continue;
            }
            if let Some(scale) = unit_scale(u) {
                let d = v * scale;
                let after = [word(i + 2), word(i + 3)];
                let clearance_word = |c: &str| c.starts_with("clear") || c == "distance" || c == "margin" || c == "away" || c == "from" || c == "keep" || c == "keeping";
                let stop_clause = clause.iter().any(|c| STOP_WORDS.contains(c));
                if !stop_clause && (clause.iter().any(|c| clearance_word(c)) || after.iter().any(|c| clearance_word(c))) {
                    p.clearance_m = Some(d);
                    // "keep 0.5 m from X", "0.5 m clearance from X": X is kept clear of.
                    if after.contains(&"from") || after.contains(&"of") || clause.iter().any(|c| matches!(*c, "keep" | "keeping" | "stay" | "staying")) {
                        mode = Mode::Avoid;
                    }
                } else {
                    p.stop_m = Some(d);
                }
                i += 2;
                continue;
            }
        }
        // Object phrases (before the turn words: "the left box", "the box on the left").
        if (mode != Mode::None || !matches!(w, "left" | "right") || ARTICLES.contains(&word(i.wrapping_sub(1))))
            && let Some(ph) = object_phrase(&t, i)
        {
            let mut refs = ph.refs;
            match mode {
                Mode::Avoid => {
                    if let Some(side @ (Qualifier::Left | Qualifier::Right)) = ph.trailing {
                        p.turn = Some(if side == Qualifier::Left { TurnDirection::Left } else { TurnDirection::Right });
                    }
                    for r in refs {
                        if !p.avoid.contains(&r) {
                            p.avoid.push(r);
                        }
                    }
                }
                Mode::Between => p.between.append(&mut refs),
                Mode::Target | Mode::None => {
                    if p.target.is_none()
                        && let Some(mut r) = refs.into_iter().next()
                    {
                        if ph.trailing.is_some() {
                            r.qualifier = ph.trailing;
                        }
                        p.target = Some(r);
                    }
                }
            }
            i += ph.used.max(1);
            continue;
        }
        match w {
            "slowly" | "slow" | "carefully" | "gently" | "cautiously" => p.speed = SpeedWord::Slow,
            "quickly" | "fast" | "quick" | "rapidly" | "hurry" | "swiftly" => {
                p.speed = SpeedWord::Fast;
                mode = Mode::Target;
            }
            // "right at it", "right in front of": an intensifier, not a turn.
            "right" if matches!(word(i + 1), "at" | "in" | "next" | "behind" | "beside" | "there" | "here" | "up" | "away" | "now") => {}
            // "keeping left of X": pass X on that side.
            "left" | "right" if word(i + 1) == "of" => {
                p.turn = Some(if w == "left" { TurnDirection::Left } else { TurnDirection::Right });
                mode = Mode::Avoid;
                i += 2;
                continue;
            }
            "left" | "right" => {
                let prev = word(i.wrapping_sub(1));
                let side = if w == "left" { TurnDirection::Left } else { TurnDirection::Right };
                if TURN_VERBS.contains(&prev) || matches!(prev, "the" | "to" | "a" | "and" | "," | "then") || p.target.is_none() {
                    p.turn = Some(side);
                }
            }
            "follow" | "following" => {
                p.follow = true;
                saw_motion = true;
                mode = Mode::Target;
            }
            "next" | "beside" | "besides" | "alongside" if w != "next" || word(i + 1) == "to" => {
                p.stop_side = StopSide::Beside;
                mode = Mode::Target;
                saw_motion = true;
                if w == "next" {
                    i += 1;
                }
            }
            "behind" => {
                p.stop_side = StopSide::Behind;
                mode = Mode::Target;
                saw_motion = true;
            }
            "far" | "other" | "back" if word(i + 1) == "side" && word(i + 2) == "of" => {
                p.stop_side = StopSide::Behind;
                mode = Mode::Target;
                saw_motion = true;
                i += 3;
                continue;
            }
            "back" if word(i + 1) == "of" && ARTICLES.contains(&word(i.wrapping_sub(1))) => {
                p.stop_side = StopSide::Behind;
                mode = Mode::Target;
                saw_motion = true;
                i += 2;
                continue;
            }
            "before" | "front" if w == "before" || word(i + 1) == "of" => {
                mode = Mode::Target;
                saw_motion = true;
            }
            "at" if matches!(word(i + 1), "least" | "most") => i += 1,
            "at" if clause.iter().any(|c| STOP_WORDS.contains(c)) || word(i.wrapping_sub(1)) == "right" => {
                p.stop_side = StopSide::At;
                mode = Mode::Target;
                saw_motion = true;
            }
            "between" => {
                mode = Mode::Between;
                saw_motion = true;
            }
            "back" | "backwards" => saw_back = true,
            w if HOME_WORDS.contains(&w) && (saw_motion || saw_back) => saw_home_word = true,
            // "stop ... before X" names the target again (or "it").
            w if STOP_WORDS.contains(&w) && p.target.is_some() => mode = Mode::None,
            "clear" if word(i + 1) == "of" => {
                mode = Mode::Avoid;
                i += 1;
            }
            "away" if word(i + 1) == "from" => {
                mode = Mode::Avoid;
                i += 1;
            }
            "from" if clause.iter().any(|c| matches!(*c, "keep" | "keeping" | "stay" | "staying" | "clearance" | "distance" | "margin")) => mode = Mode::Avoid,
            "without" => mode = Mode::Avoid,
            // "to", "towards" always name where to go ("around X to Z", "between X and Y to Z").
            "to" | "towards" | "toward" | "into" | "near" | "onto" => {
                mode = Mode::Target;
                saw_motion = true;
            }
            "up" if word(i + 1) == "to" => mode = Mode::Target,
            "and" | "," if mode == Mode::Avoid || mode == Mode::Between => {}
            w if MOTION_VERBS.contains(&w) => {
                saw_motion = true;
                if mode != Mode::Between {
                    mode = Mode::Target;
                }
            }
            w if AVOID_WORDS.contains(&w) => mode = Mode::Avoid,
            _ => {}
        }
        if mode == Mode::Avoid && ALL_WORDS.contains(&w) {
            p.avoid_all = true;
        }
        // A noun after an article that is no object it knows: "the kitchen", "the chairs".
        if ARTICLES.contains(&word(i.wrapping_sub(1))) && is_unknown_noun(w) {
            if mode == Mode::Avoid {
                p.avoid_all = true;
            }
            p.unknown_nouns.push(w.to_string());
        }
        i += 1;
    }
    // An object named with no verb or place to go ("pick up the blue box") is no destination.
    if !saw_motion {
        p.target = None;
    }
    if p.target.is_none() && (saw_home_word || (saw_back && saw_motion)) {
        p.home = true;
    }
    if p.home || p.target.is_some() {
        // "the camera" etc. were read as places, not unknown objects.
        p.unknown_nouns.retain(|n| !HOME_WORDS.contains(&n.as_str()));
    }
    if p.target.is_some() && p.turn.is_some() && p.turn_deg.is_none() {
        // "turn left, then go to X": the turn is a side preference; no angle is implied.
    }
    p
}

fn is_unknown_noun(w: &str) -> bool {
    !w.is_empty()
        && w.chars().all(char::is_alphabetic)
        && ColourName::parse(w).is_none()
        && ShapeName::parse(w).is_none()
        && Qualifier::parse(w).is_none()
        && !GENERIC_NOUNS.contains(&w)
        && !ALL_WORDS.contains(&w)
        && !NOT_NOUNS.contains(&w)
        && !HOME_WORDS.contains(&w)
        && !ARTICLES.contains(&w)
        && !NUMBERS.iter().any(|(n, _)| *n == w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(c: Option<ColourName>, s: Option<ShapeName>) -> ObjectRef {
        ObjectRef::new(c, s)
    }

    #[test]
    fn parses_targets_avoid_lists_speeds_and_distances() {
        let p = parse_command("Go to the red box slowly and stop 0.5 m before it");
        assert_eq!(p.target, Some(r(Some(ColourName::Red), Some(ShapeName::Box))));
        assert_eq!((p.speed, p.stop_m), (SpeedWord::Slow, Some(0.5)));
        let p = parse_command("go to the red box, keep clear of the yellow cylinder, the purple box and the green cylinder");
        assert_eq!(p.avoid.len(), 3);
        assert_eq!(p.avoid[1], r(Some(ColourName::Purple), Some(ShapeName::Box)));
        let p = parse_command("walk to the red box and avoid the obstacles");
        assert!(p.avoid_all && p.avoid.is_empty());
        let p = parse_command("turn left and drive to the blue one at 0.3 m/s, stop 30cm in front of it");
        assert_eq!(p.target, Some(r(Some(ColourName::Blue), None)));
        assert_eq!((p.turn, p.speed, p.stop_m), (Some(TurnDirection::Left), SpeedWord::Exact(0.3), Some(0.3)));
        let p = parse_command("navigate quickly to the cylinder keeping 0.4 m clearance from the green box");
        assert_eq!(p.target, Some(r(None, Some(ShapeName::Cylinder))));
        assert_eq!((p.speed, p.clearance_m, p.stop_m), (SpeedWord::Fast, Some(0.4), None));
        let p = parse_command("follow the orange cube");
        assert!(p.follow);
        assert_eq!(p.target, Some(r(Some(ColourName::Orange), Some(ShapeName::Box))));
        let p = parse_command("drive to the blue box and keep away from the green cylinder, keep a distance of 0.4 m");
        assert_eq!(p.avoid, vec![r(Some(ColourName::Green), Some(ShapeName::Cylinder))]);
        assert_eq!(p.clearance_m, Some(0.4));
    }

    #[test]
    fn around_x_to_z_goes_to_z() {
        let p = parse_command("Walk around the blue box to the red box.");
        assert_eq!(p.target, Some(r(Some(ColourName::Red), Some(ShapeName::Box))));
        assert_eq!(p.avoid, vec![r(Some(ColourName::Blue), Some(ShapeName::Box))]);
    }

    #[test]
    fn unknown_commands_say_what_was_understood_and_the_closest_form() {
        let p = parse_command("go to the kitchen");
        assert!(!p.is_navigation());
        let m = not_understood("go to the kitchen", &p);
        assert!(m.contains("\"kitchen\" is not an object"), "{m}");
        assert!(m.contains("understood: not objects it can find: kitchen; the closest form it knows: \"go "), "{m}");
        let p = parse_command("Make me a sandwich");
        assert!(!p.is_navigation(), "{p:?}");
    }
}
