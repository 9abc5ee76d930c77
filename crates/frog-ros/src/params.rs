//! ROS 2 command-line arguments (`--ros-args -p name:=value -r
//! __node:=name -r __ns:=/ns`), which `ros2-client` does not parse, and
//! the environment variables of ROS 2 (`ROS_DOMAIN_ID`,
//! `ROS_LOCALHOST_ONLY`).

use std::collections::BTreeMap;

/// A parameter value, typed as ROS 2 types command-line values (YAML
/// scalars).
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    Bool(bool),
    Integer(i64),
    Double(f64),
    String(String),
}

impl ParamValue {
    /// The value of `text` as ROS 2 reads `-p name:=text`.
    pub fn parse(text: &str) -> Self {
        let t = text.trim();
        match t {
            "true" | "True" | "TRUE" => return Self::Bool(true),
            "false" | "False" | "FALSE" => return Self::Bool(false),
            _ => {}
        }
        if let Ok(i) = t.parse::<i64>() {
            return Self::Integer(i);
        }
        if t.chars().any(|c| c.is_ascii_digit()) {
            if let Ok(f) = t.parse::<f64>() {
                return Self::Double(f);
            }
        }
        let unquoted = if t.len() >= 2
            && ((t.starts_with('\'') && t.ends_with('\''))
                || (t.starts_with('"') && t.ends_with('"')))
        {
            &t[1..t.len() - 1]
        } else {
            t
        };
        Self::String(unquoted.to_string())
    }

    /// The value as given on a command line (`1000.0`, `"nan"`, `true`),
    /// numbers far from 1 with an exponent (no 300-digit decimals).
    pub fn shown(&self) -> String {
        match self {
            Self::Bool(b) => b.to_string(),
            Self::Integer(i) => i.to_string(),
            Self::Double(d) => show_number(*d),
            Self::String(t) => format!("{t:?}"),
        }
    }

    fn type_name(&self) -> &'static str {
        match self {
            Self::Bool(_) => "a bool",
            Self::Integer(_) => "an integer",
            Self::Double(_) => "a double",
            Self::String(_) => "a string",
        }
    }
}

/// `v` for a message: with an exponent when far from 1 (`1e300`, `1e-300`),
/// as a double reads (`1000.0`) otherwise.
pub fn show_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v:?}")
    }
}

/// Why the arguments or environment cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("argument {0:?}: only ROS arguments are taken here (`--ros-args -p name:=value -r __node:=name -r __ns:=/ns`)")]
    NotRosArgument(String),
    #[error("{flag} needs a `name:=value` after it")]
    MissingValue { flag: String },
    #[error("{flag} {text:?}: expected `name:=value`")]
    BadAssignment { flag: String, text: String },
    #[error("--ros-args {0}: not supported here (give parameters with -p name:=value)")]
    Unsupported(String),
    #[error("unknown parameter {name:?}; this node takes: {known}")]
    Unknown { name: String, known: String },
    #[error("parameter {name} := {value}: expected {expected}")]
    Type {
        name: String,
        value: String,
        expected: &'static str,
    },
    #[error("{name}={value}: expected {expected}")]
    Environment {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("{what} {value:?}: {reason}")]
    Name {
        what: &'static str,
        value: String,
        reason: String,
    },
}

/// What `--ros-args` sections said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    pub params: BTreeMap<String, ParamValue>,
    /// The text of each parameter as given (string parameters keep it:
    /// `model_file:=007` is the file `007`, not the number 7).
    pub raw: BTreeMap<String, String>,
    /// `-r __node:=name`.
    pub node_name: Option<String>,
    /// `-r __ns:=/ns`.
    pub namespace: Option<String>,
    /// Topic remappings `-r from:=to`, in order.
    pub remaps: Vec<(String, String)>,
    /// `--log-level LEVEL`.
    pub log_level: Option<String>,
    /// Rules this node does not apply, as given, with why: addressed to
    /// another node (`other:__ns:=/x`, `-p other:name:=v`) or service
    /// remaps (`rosservice://`; the node offers no services). Kept so the
    /// node can say it ignored them.
    pub ignored: Vec<String>,
}

/// A `-r` or `-p` target: an optional `node:` prefix, then (remaps) an
/// optional `rostopic://` or `rosservice://` scheme, then the name.
#[derive(Debug, PartialEq)]
struct Target<'a> {
    node: Option<&'a str>,
    service: bool,
    name: &'a str,
}

impl<'a> Target<'a> {
    fn parse(flag: &str, text: &str, target: &'a str) -> Result<Self, ParamError> {
        let bad = || ParamError::BadAssignment {
            flag: flag.to_string(),
            text: text.to_string(),
        };
        let (prefix, rest, service) = if let Some(at) = target.find("rostopic://") {
            (&target[..at], &target[at + "rostopic://".len()..], false)
        } else if let Some(at) = target.find("rosservice://") {
            (&target[..at], &target[at + "rosservice://".len()..], true)
        } else {
            match target.split_once(':') {
                Some((node, name)) => (&target[..node.len() + 1], name, false),
                None => ("", target, false),
            }
        };
        // `node:` before the name (or the scheme); ROS names hold no `:`.
        // A node name is one ROS name token: a letter or `_`, then
        // letters, digits and `_` (rcl refuses anything else there).
        let token = |n: &str| {
            n.chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        };
        let node = match prefix {
            "" => None,
            p => match p.strip_suffix(':') {
                Some(n) if token(n) => Some(n),
                _ => return Err(bad()),
            },
        };
        if rest.is_empty() || rest.contains(':') {
            return Err(bad());
        }
        Ok(Self {
            node,
            service,
            name: rest,
        })
    }
}

/// One `-r from:=to` rule as given, resolved once the node's names are known.
struct RemapRule {
    /// The `node:` prefix, if any.
    node: Option<String>,
    /// `rosservice://`.
    service: bool,
    from: String,
    to: String,
    /// The argument as given, for the log.
    text: String,
}

impl RemapRule {
    /// `__node` (or its old spelling `__name`): renames the node.
    fn renames_node(&self) -> bool {
        matches!(self.from.as_str(), "__node" | "__name")
    }
}

/// A node's fully qualified name (`/ns/name`, `/name` in the root).
fn fully_qualified(namespace: &str, name: &str) -> String {
    let ns = namespace.trim_end_matches('/');
    if ns.is_empty() {
        format!("/{name}")
    } else if ns.starts_with('/') {
        format!("{ns}/{name}")
    } else {
        format!("/{ns}/{name}")
    }
}

impl RosArgs {
    /// Parses everything after the subcommand. Arguments outside a
    /// `--ros-args` section (or after its `--`) are errors.
    pub fn parse<S: AsRef<str>>(args: &[S]) -> Result<Self, ParamError> {
        let mut out = RosArgs::default();
        // Rules in order, resolved once the node's names are known.
        let mut remap_rules: Vec<RemapRule> = Vec::new();
        let mut param_rules: Vec<(Option<String>, String, String, String)> = Vec::new();
        let mut in_ros = false;
        let mut i = 0;
        while i < args.len() {
            let a = args[i].as_ref();
            i += 1;
            if a == "--ros-args" {
                in_ros = true;
                continue;
            }
            if !in_ros {
                return Err(ParamError::NotRosArgument(a.to_string()));
            }
            if a == "--" {
                in_ros = false;
                continue;
            }
            let (flag, inline) = match a.split_once('=') {
                Some((f, v)) if f.starts_with("--") => (f, Some(v)),
                _ => (a, None),
            };
            let mut value = |flag: &str| -> Result<String, ParamError> {
                if let Some(v) = inline {
                    return Ok(v.to_string());
                }
                let v = args.get(i).map(|s| s.as_ref().to_string()).ok_or_else(|| {
                    ParamError::MissingValue {
                        flag: flag.to_string(),
                    }
                })?;
                i += 1;
                Ok(v)
            };
            match flag {
                "-p" | "--param" => {
                    let text = value(flag)?;
                    let (target, v) = assignment(flag, &text)?;
                    let t = Target::parse(flag, &text, &target)?;
                    if t.service || target.contains("://") {
                        return Err(ParamError::BadAssignment {
                            flag: flag.to_string(),
                            text,
                        });
                    }
                    param_rules.push((
                        t.node.map(str::to_string),
                        t.name.to_string(),
                        v,
                        format!("{flag} {text}"),
                    ));
                }
                "-r" | "--remap" => {
                    let text = value(flag)?;
                    let (target, to) = assignment(flag, &text)?;
                    let t = Target::parse(flag, &text, &target)?;
                    remap_rules.push(RemapRule {
                        node: t.node.map(str::to_string),
                        service: t.service,
                        from: t.name.to_string(),
                        to,
                        text: format!("{flag} {text}"),
                    });
                }
                "--log-level" => {
                    let level = value(flag).map_err(|_| {
                        ParamError::Unsupported(
                            "--log-level needs a level (debug, info, warn, error, fatal)".into(),
                        )
                    })?;
                    if !["debug", "info", "warn", "error", "fatal"]
                        .contains(&level.to_ascii_lowercase().as_str())
                    {
                        return Err(ParamError::Unsupported(format!(
                            "--log-level {level}: expected debug, info, warn, error or fatal"
                        )));
                    }
                    out.log_level = Some(level);
                }
                "-e" | "--enclave" => {
                    // Security enclaves: nothing to do without DDS security.
                    value(flag)?;
                }
                "--disable-rosout-logs"
                | "--enable-rosout-logs"
                | "--disable-stdout-logs"
                | "--enable-stdout-logs"
                | "--disable-external-lib-logs" => {}
                other => return Err(ParamError::Unsupported(other.to_string())),
            }
        }
        // As rcl resolves them: `__node` rules match the node's name in
        // the code; `__ns` and topic rules the name after `__node`; node
        // parameters the fully qualified name after both. The first
        // matching remap rule wins; of parameters, the last assignment.
        let default = crate::node::DEFAULT_NODE_NAME;
        // Whether `rule` is this node's, `name` being its name after
        // `__node` rules (which themselves match the code's name).
        let mine = |rule: &RemapRule, name: &str| {
            let target = if rule.renames_node() { default } else { name };
            !rule.service && rule.node.as_deref().is_none_or(|n| n == target)
        };
        out.node_name = remap_rules
            .iter()
            .find(|r| r.renames_node() && mine(r, default))
            .map(|r| r.to.clone());
        let name = out.node_name.clone().unwrap_or_else(|| default.to_string());
        out.namespace = remap_rules
            .iter()
            .find(|r| r.from == "__ns" && mine(r, &name))
            .map(|r| r.to.clone());
        let fqn = fully_qualified(out.namespace.as_deref().unwrap_or("/"), &name);
        for rule in remap_rules {
            if rule.service {
                out.ignored.push(format!(
                    "{}: a service remap (this node offers no services)",
                    rule.text
                ));
            } else if !mine(&rule, &name) {
                out.ignored.push(format!(
                    "{}: addressed to another node (this one is {fqn})",
                    rule.text
                ));
            } else if !rule.renames_node() && rule.from != "__ns" {
                out.remaps.push((rule.from, rule.to));
            }
        }
        for (node, name_, v, text) in param_rules {
            if node
                .as_deref()
                .is_none_or(|n| fully_qualified("/", n) == fqn)
            {
                out.params.insert(name_.clone(), ParamValue::parse(&v));
                out.raw.insert(name_, v);
            } else {
                out.ignored.push(format!(
                    "{text}: addressed to another node (this one is {fqn})"
                ));
            }
        }
        Ok(out)
    }
}

fn assignment(flag: &str, text: &str) -> Result<(String, String), ParamError> {
    match text.split_once(":=") {
        Some((name, value)) if !name.is_empty() => Ok((name.to_string(), value.to_string())),
        _ => Err(ParamError::BadAssignment {
            flag: flag.to_string(),
            text: text.to_string(),
        }),
    }
}

/// Typed access to declared parameters; anything undeclared is an error
/// (a misspelt parameter must not be silently ignored).
pub struct Params<'a> {
    given: &'a BTreeMap<String, ParamValue>,
    raw: Option<&'a BTreeMap<String, String>>,
    known: &'a [&'a str],
}

impl<'a> Params<'a> {
    /// Checks that every given parameter is one of `known`.
    pub fn new(
        given: &'a BTreeMap<String, ParamValue>,
        known: &'a [&'a str],
    ) -> Result<Self, ParamError> {
        if let Some(name) = given.keys().find(|k| !known.contains(&k.as_str())) {
            return Err(ParamError::Unknown {
                name: name.clone(),
                known: known.join(", "),
            });
        }
        Ok(Self {
            given,
            raw: None,
            known,
        })
    }

    /// Also keeps the given text of string parameters.
    pub fn with_raw(mut self, raw: &'a BTreeMap<String, String>) -> Self {
        self.raw = Some(raw);
        self
    }

    fn type_error(name: &str, v: &ParamValue, expected: &'static str) -> ParamError {
        ParamError::Type {
            name: name.to_string(),
            value: format!("{} ({})", v.shown(), v.type_name()),
            expected,
        }
    }

    fn get(&self, name: &str) -> Option<&ParamValue> {
        debug_assert!(self.known.contains(&name), "{name} not declared");
        self.given.get(name)
    }

    /// A string parameter (numbers and booleans given for it are taken as
    /// their text, as a topic named `/1` would be).
    pub fn string(&self, name: &str) -> Option<String> {
        if let Some(text) = self.raw.and_then(|r| r.get(name)) {
            if self.given.contains_key(name) {
                return Some(match ParamValue::parse(text) {
                    ParamValue::String(s) => s,
                    _ => text.trim().to_string(),
                });
            }
        }
        self.get(name).map(|v| match v {
            ParamValue::String(s) => s.clone(),
            ParamValue::Bool(b) => b.to_string(),
            ParamValue::Integer(i) => i.to_string(),
            ParamValue::Double(d) => d.to_string(),
        })
    }

    /// A finite double (integers accepted).
    pub fn double(&self, name: &str) -> Result<Option<f64>, ParamError> {
        match self.get(name) {
            None => Ok(None),
            Some(ParamValue::Double(d)) if d.is_finite() => Ok(Some(*d)),
            Some(ParamValue::Integer(i)) => Ok(Some(*i as f64)),
            Some(v) => Err(Self::type_error(name, v, "a finite number")),
        }
    }

    /// A finite double for which `accept` holds, else an error saying it
    /// was `expected` (the value shown as given, [`show_number`]).
    pub fn double_in(
        &self,
        name: &str,
        accept: impl Fn(f64) -> bool,
        expected: &'static str,
    ) -> Result<Option<f64>, ParamError> {
        match self.double(name)? {
            Some(v) if !accept(v) => Err(ParamError::Type {
                name: name.to_string(),
                value: show_number(v),
                expected,
            }),
            v => Ok(v),
        }
    }

    /// A boolean.
    pub fn bool(&self, name: &str) -> Result<Option<bool>, ParamError> {
        match self.get(name) {
            None => Ok(None),
            Some(ParamValue::Bool(b)) => Ok(Some(*b)),
            Some(v) => Err(Self::type_error(name, v, "true or false")),
        }
    }

    /// An integer in `range`.
    pub fn integer(
        &self,
        name: &str,
        range: std::ops::RangeInclusive<i64>,
        expected: &'static str,
    ) -> Result<Option<i64>, ParamError> {
        match self.get(name) {
            None => Ok(None),
            Some(ParamValue::Integer(i)) if range.contains(i) => Ok(Some(*i)),
            Some(v) => Err(Self::type_error(name, v, expected)),
        }
    }
}

/// `ROS_DOMAIN_ID` (0 when unset or empty, as ROS 2).
pub fn domain_id_from_env(value: Option<&str>) -> Result<u16, ParamError> {
    match value.map(str::trim) {
        None | Some("") => Ok(0),
        Some(v) => match v.parse::<u16>() {
            // RTPS port arithmetic leaves 0..=232 on Linux.
            Ok(d) if d <= 232 => Ok(d),
            _ => Err(ParamError::Environment {
                name: "ROS_DOMAIN_ID",
                value: v.to_string(),
                expected: "an integer from 0 to 232",
            }),
        },
    }
}

/// `ROS_LOCALHOST_ONLY` (`1`: loopback only; unset, empty or `0`: every
/// interface).
pub fn localhost_only_from_env(value: Option<&str>) -> Result<bool, ParamError> {
    match value.map(str::trim) {
        None | Some("") | Some("0") => Ok(false),
        Some("1") => Ok(true),
        Some(v) => Err(ParamError::Environment {
            name: "ROS_LOCALHOST_ONLY",
            value: v.to_string(),
            expected: "0 or 1",
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_issue_command_line() {
        let args = [
            "--ros-args",
            "-p",
            "model_file:=M.onnx",
            "-p",
            "laser_topic:=/scan",
            "-r",
            "__node:=people",
            "-r",
            "__ns:=/robot1",
        ];
        let r = RosArgs::parse(&args).unwrap();
        assert_eq!(r.params["model_file"], ParamValue::String("M.onnx".into()));
        assert_eq!(r.params["laser_topic"], ParamValue::String("/scan".into()));
        assert_eq!(r.node_name.as_deref(), Some("people"));
        assert_eq!(r.namespace.as_deref(), Some("/robot1"));
    }

    #[test]
    fn rules_for_another_node_are_ignored() {
        let me = crate::node::DEFAULT_NODE_NAME;
        let mine_ns = format!("{me}:__ns:=/mine");
        let args = [
            "--ros-args",
            "-r",
            "other:__ns:=/elsewhere",
            "-r",
            "other:__node:=x",
            "-p",
            "other:laser_topic:=/rear",
            "-r",
            "other:/scan:=/rear",
            "-r",
            &mine_ns,
            "-r",
            "/people:=/robot/people",
            "-r",
            "rostopic:///scan:=/front/scan",
            "-r",
            "rosservice://list:=/x",
        ];
        let r = RosArgs::parse(&args).unwrap();
        assert_eq!(r.namespace.as_deref(), Some("/mine"));
        assert_eq!(r.node_name, None);
        assert!(r.params.is_empty());
        assert_eq!(
            r.remaps,
            vec![
                ("/people".to_string(), "/robot/people".to_string()),
                ("/scan".to_string(), "/front/scan".to_string())
            ]
        );
        let ignored: Vec<&str> = r
            .ignored
            .iter()
            .map(|s| s.split(": ").next().unwrap())
            .collect();
        assert_eq!(
            ignored,
            vec![
                "-r other:__ns:=/elsewhere",
                "-r other:__node:=x",
                "-r other:/scan:=/rear",
                "-r rosservice://list:=/x",
                "-p other:laser_topic:=/rear",
            ]
        );
        assert!(r.ignored[0].ends_with(&format!("(this one is /mine/{me})")));
    }

    #[test]
    fn node_prefixes_resolve_as_rcl_does() {
        let me = crate::node::DEFAULT_NODE_NAME;
        // `__ns` and topic rules are addressed by the name after `__node`.
        let r = RosArgs::parse(&[
            "--ros-args",
            "-r",
            "__node:=left",
            "-r",
            "left:__ns:=/front",
            "-r",
            "left:scan:=/front/scan",
            "-p",
            "left:laser_topic:=/x",
        ])
        .unwrap();
        assert_eq!(r.node_name.as_deref(), Some("left"));
        assert_eq!(r.namespace.as_deref(), Some("/front"));
        assert_eq!(
            r.remaps,
            vec![("scan".to_string(), "/front/scan".to_string())]
        );
        // Parameters by the fully qualified name: /front/left is not /left.
        assert!(
            r.params.is_empty() && r.ignored.len() == 1,
            "{:?}",
            r.ignored
        );
        // `__node` rules by the name in the code; the first match wins.
        let node_rule = format!("{me}:__node:=a");
        let r = RosArgs::parse(&[
            "--ros-args",
            "-r",
            &node_rule,
            "-r",
            "__node:=b",
            "-r",
            "a:__node:=c",
        ])
        .unwrap();
        assert_eq!(r.node_name.as_deref(), Some("a"));
        assert_eq!(r.ignored.len(), 1);
        // In the root namespace, `-p name:param:=v` is this node's.
        let p = format!("{me}:laser_topic:=/front");
        let r = RosArgs::parse(&["--ros-args", "-p", &p]).unwrap();
        assert_eq!(r.params["laser_topic"], ParamValue::String("/front".into()));
        let r = RosArgs::parse(&["--ros-args", "-r", "__ns:=/r1", "-p", &p]).unwrap();
        assert!(r.params.is_empty() && r.ignored.len() == 1);
        // Malformed targets are errors, not silently someone else's.
        for bad in [
            ":__ns:=/a",
            "a:b:c:=d",
            "/ns/node:x:=1",
            "a::=b",
            "rostopic://:=x",
            "*:__ns:=/a",
            " frog_people_detector:__ns:=/a",
            "fr\u{f6}g:__ns:=/a",
            "a=b:__ns:=/a",
            "9a:__ns:=/a",
        ] {
            assert!(
                matches!(
                    RosArgs::parse(&["--ros-args", "-r", bad]),
                    Err(ParamError::BadAssignment { .. })
                ),
                "{bad}"
            );
        }
        assert!(matches!(
            RosArgs::parse(&["--ros-args", "-p", ":x:=1"]),
            Err(ParamError::BadAssignment { .. })
        ));
    }

    #[test]
    fn values_are_typed_like_ros() {
        assert_eq!(ParamValue::parse("true"), ParamValue::Bool(true));
        assert_eq!(ParamValue::parse("3"), ParamValue::Integer(3));
        assert_eq!(ParamValue::parse("0.22"), ParamValue::Double(0.22));
        assert_eq!(ParamValue::parse("-1e-3"), ParamValue::Double(-1e-3));
        assert_eq!(ParamValue::parse("inf"), ParamValue::String("inf".into()));
        assert_eq!(ParamValue::parse("'0.5'"), ParamValue::String("0.5".into()));
        assert_eq!(ParamValue::parse(""), ParamValue::String("".into()));
    }

    #[test]
    fn bad_arguments_are_errors() {
        assert!(matches!(
            RosArgs::parse(&["-p", "a:=1"]),
            Err(ParamError::NotRosArgument(_))
        ));
        assert!(matches!(
            RosArgs::parse(&["--ros-args", "-p"]),
            Err(ParamError::MissingValue { .. })
        ));
        assert!(matches!(
            RosArgs::parse(&["--ros-args", "-p", "a=1"]),
            Err(ParamError::BadAssignment { .. })
        ));
        assert!(matches!(
            RosArgs::parse(&["--ros-args", "--params-file", "x.yaml"]),
            Err(ParamError::Unsupported(_))
        ));
        assert!(matches!(
            RosArgs::parse(&["--ros-args", "-p", "a:=1", "--", "extra"]),
            Err(ParamError::NotRosArgument(_))
        ));
        let given = RosArgs::parse(&["--ros-args", "-p", "score_treshold:=0.5"]).unwrap();
        assert!(matches!(
            Params::new(&given.params, &["score_threshold"]),
            Err(ParamError::Unknown { .. })
        ));
        let given = RosArgs::parse(&["--ros-args", "-p", "x:=abc", "-p", "n:=-3"]).unwrap();
        let p = Params::new(&given.params, &["x", "n"]).unwrap();
        assert!(p.double("x").is_err());
        assert!(p.bool("x").is_err());
        assert!(p.integer("n", 1..=64, "1 to 64").is_err());
    }

    #[test]
    fn environment_is_checked() {
        assert_eq!(domain_id_from_env(None), Ok(0));
        assert_eq!(domain_id_from_env(Some("42")), Ok(42));
        assert!(domain_id_from_env(Some("233")).is_err());
        assert!(domain_id_from_env(Some("x")).is_err());
        assert_eq!(localhost_only_from_env(Some("1")), Ok(true));
        assert_eq!(localhost_only_from_env(Some("0")), Ok(false));
        assert!(localhost_only_from_env(Some("yes")).is_err());
    }
}
