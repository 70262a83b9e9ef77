//! The ROS 2 command-line arguments that `ros2 run` and `ros2 launch` pass to a node.
//!
//! rcl parses these in C for rclcpp/rclpy nodes; ros2-client has no equivalent, so this module implements
//! the subset a node needs to behave like any other ROS 2 node when launched:
//!
//! - `--ros-args … [--]` sections (several allowed; everything outside them is left for the program),
//! - `-p name:=value` / `--param name:=value` (value parsed as YAML, like rcl does), optionally
//!   node-qualified: `-p dfps_nav_local_planner:max_speed:=0.3`,
//! - `--params-file FILE`: ROS parameter YAML (`node_name: {ros__parameters: …}`, `/**:` wildcards,
//!   fully-qualified `/ns/node:` keys; nested maps flatten to dotted names),
//! - `-r from:=to` / `--remap from:=to` topic remaps (optionally node-qualified), and the special
//!   `__node:=`, `__name:=`, `__ns:=` remaps that rename the node,
//! - everything else rcl knows (`--log-level`, `--enclave`, `--disable-rosout-logs`, …) is accepted and
//!   ignored with a warning, never an error: a launch file written for a newer distro must not crash the
//!   robot's planner.
//!
//! Precedence follows rcl: parameter files apply in order, entries later in a file override earlier ones,
//! and `-p` overrides beat every file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A parameter value as given on the command line or in a params file.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// YAML `true` / `false`.
    Bool(bool),
    /// A YAML integer.
    Int(i64),
    /// A YAML float.
    Double(f64),
    /// Any other scalar.
    Str(String),
    /// A YAML sequence or map; no parameter of this node takes one, it is kept only to name it in errors.
    Other(String),
}

impl ParamValue {
    /// The ROS type name, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::Bool(_) => "bool",
            ParamValue::Int(_) => "integer",
            ParamValue::Double(_) => "double",
            ParamValue::Str(_) => "string",
            ParamValue::Other(_) => "array/map",
        }
    }

    fn from_yaml(v: &serde_yaml_ng::Value) -> ParamValue {
        use serde_yaml_ng::Value;
        match v {
            Value::Bool(b) => ParamValue::Bool(*b),
            Value::Number(n) => match n.as_i64() {
                Some(i) => ParamValue::Int(i),
                None => ParamValue::Double(n.as_f64().unwrap_or(f64::NAN)),
            },
            Value::String(s) => ParamValue::Str(s.clone()),
            Value::Null => ParamValue::Str(String::new()),
            other => ParamValue::Other(serde_yaml_ng::to_string(other).unwrap_or_default().trim().to_string()),
        }
    }

    /// Parse a `-p name:=VALUE` value the way rcl does: as a YAML scalar (`1` is an integer, `1.0` a double,
    /// `true` a bool, anything unparsable a string).
    pub fn parse_cli(text: &str) -> ParamValue {
        match serde_yaml_ng::from_str::<serde_yaml_ng::Value>(text) {
            Ok(v) => ParamValue::from_yaml(&v),
            Err(_) => ParamValue::Str(text.to_string()),
        }
    }
}

impl std::fmt::Display for ParamValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Int(i) => write!(f, "{i}"),
            ParamValue::Double(d) => write!(f, "{d}"),
            ParamValue::Str(s) => write!(f, "{s:?}"),
            ParamValue::Other(s) => write!(f, "{s}"),
        }
    }
}

/// Where a parameter value came from, so an error can tell the user which line to fix.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamSource {
    /// Built-in default.
    Default,
    /// `--params-file FILE`.
    File(PathBuf),
    /// `-p name:=value`.
    CommandLine,
}

impl std::fmt::Display for ParamSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamSource::Default => write!(f, "the default"),
            ParamSource::File(p) => write!(f, "params file {}", p.display()),
            ParamSource::CommandLine => write!(f, "`-p` on the command line"),
        }
    }
}

/// One topic remap rule `from:=to`, optionally restricted to one node.
#[derive(Debug, Clone, PartialEq)]
pub struct Remap {
    /// Node name the rule applies to (`node:from:=to`); `None` = every node.
    pub node: Option<String>,
    /// Name to match, as written (relative, absolute or `~/private`).
    pub from: String,
    /// Replacement, as written.
    pub to: String,
}

/// Why the ROS arguments could not be used.
#[derive(Debug, thiserror::Error)]
pub enum RosArgsError {
    /// A flag that needs a value came last.
    #[error("ROS argument `{flag}` needs a value after it (e.g. `{flag} {example}`)")]
    MissingValue {
        /// The flag.
        flag: String,
        /// An example value.
        example: &'static str,
    },
    /// A `-p` or `-r` argument without `:=`.
    #[error("ROS argument `{flag} {arg}` must have the form `{form}`")]
    BadAssignment {
        /// The flag.
        flag: String,
        /// What was given.
        arg: String,
        /// The expected form.
        form: &'static str,
    },
    /// A params file could not be read.
    #[error("cannot read params file {path}: {source}; check the path given to --params-file")]
    ReadFile {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A params file is not valid ROS parameter YAML.
    #[error("params file {path} is not valid ROS 2 parameter YAML: {reason}")]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// The result of parsing the command line: what the node should be called, its parameter overrides and
/// remaps, and what the program itself should see.
#[derive(Debug, Clone, Default)]
pub struct RosArgs {
    /// `__node:=` / `__name:=` override.
    pub node_name: Option<String>,
    /// `__ns:=` override.
    pub namespace: Option<String>,
    /// Parameter files in the order given.
    pub params_files: Vec<PathBuf>,
    /// `-p` overrides in order: `(node qualifier, name, value)`.
    pub param_overrides: Vec<(Option<String>, String, ParamValue)>,
    /// Remap rules in order.
    pub remaps: Vec<Remap>,
    /// Arguments outside `--ros-args` sections (without the program name).
    pub user_args: Vec<String>,
    /// Things that were accepted but ignored; the node logs each once at start.
    pub warnings: Vec<String>,
}

/// rcl flags that take one value and that this node accepts but does not act on.
const IGNORED_WITH_VALUE: &[&str] = &["--log-level", "--log-config-file", "--enclave", "-e", "--log-file-name"];
/// rcl flags without a value that this node accepts but does not act on.
const IGNORED_FLAGS: &[&str] = &[
    "--enable-rosout-logs",
    "--disable-rosout-logs",
    "--enable-stdout-logs",
    "--disable-stdout-logs",
    "--enable-external-lib-logs",
    "--disable-external-lib-logs",
];

impl RosArgs {
    /// Parse `args` (without the program name). Never fails on an unknown ROS flag (it is recorded in
    /// [`RosArgs::warnings`]); fails only when a known flag is malformed.
    pub fn parse<I, S>(args: I) -> Result<RosArgs, RosArgsError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let mut out = RosArgs::default();
        let mut it = args.into_iter().map(Into::into).peekable();
        let mut in_ros = false;
        while let Some(a) = it.next() {
            if !in_ros {
                if a == "--ros-args" {
                    in_ros = true;
                } else if let Some(v) = a.strip_prefix("__node:=").or_else(|| a.strip_prefix("__name:=")) {
                    // Pre-Dashing style, still written by some launch files.
                    out.node_name = Some(v.to_string());
                } else if let Some(v) = a.strip_prefix("__ns:=") {
                    out.namespace = Some(v.to_string());
                } else {
                    out.user_args.push(a);
                }
                continue;
            }
            match a.as_str() {
                "--" => in_ros = false,
                "--ros-args" => {}
                "-p" | "--param" => {
                    let v = it
                        .next()
                        .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone(), example: "max_speed:=0.4" })?;
                    let (lhs, value) = v.split_once(":=").ok_or_else(|| RosArgsError::BadAssignment {
                        flag: a.clone(),
                        arg: v.clone(),
                        form: "name:=value",
                    })?;
                    let (node, name) = split_node_qualifier(lhs);
                    out.param_overrides.push((node, name.to_string(), ParamValue::parse_cli(value)));
                }
                "-r" | "--remap" => {
                    let v = it.next().ok_or_else(|| RosArgsError::MissingValue {
                        flag: a.clone(),
                        example: "cmd_vel:=/robot/cmd_vel",
                    })?;
                    let (lhs, to) = v.split_once(":=").ok_or_else(|| RosArgsError::BadAssignment {
                        flag: a.clone(),
                        arg: v.clone(),
                        form: "from:=to",
                    })?;
                    let (node, from) = split_node_qualifier(lhs);
                    match from {
                        "__node" | "__name" => out.node_name = Some(to.to_string()),
                        "__ns" => out.namespace = Some(to.to_string()),
                        _ => out.remaps.push(Remap { node, from: from.to_string(), to: to.to_string() }),
                    }
                }
                "--params-file" => {
                    let v = it.next().ok_or_else(|| RosArgsError::MissingValue {
                        flag: a.clone(),
                        example: "config/local_planner.yaml",
                    })?;
                    out.params_files.push(PathBuf::from(v));
                }
                f if IGNORED_WITH_VALUE.contains(&f) => {
                    let v = it.next().unwrap_or_default();
                    out.warnings.push(format!("ROS argument `{f} {v}` is not supported by this node; ignored"));
                }
                f if IGNORED_FLAGS.contains(&f) => {
                    out.warnings.push(format!("ROS argument `{f}` is not supported by this node; ignored"));
                }
                other => {
                    // rcl would reject these; a robot's planner should rather run and say so.
                    out.warnings.push(format!("unknown ROS argument `{other}`; ignored"));
                    // Skip a value that obviously belongs to it (not another flag).
                    if other.starts_with('-') {
                        if let Some(next) = it.peek() {
                            if !next.starts_with('-') && !next.contains(":=") {
                                let v = it.next().unwrap_or_default();
                                out.warnings.push(format!("(and its value `{v}`)"));
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
    }

    /// Resolve the final parameter values for node `node_name` in namespace `namespace` (fully qualified,
    /// starting with `/`): every params file in order, then every `-p` that applies to this node.
    pub fn resolve_params(
        &self,
        node_name: &str,
        namespace: &str,
    ) -> Result<BTreeMap<String, (ParamValue, ParamSource)>, RosArgsError> {
        let mut out = BTreeMap::new();
        for f in &self.params_files {
            for (k, v) in read_params_file(f, node_name, namespace)? {
                out.insert(k, (v, ParamSource::File(f.clone())));
            }
        }
        for (node, name, value) in &self.param_overrides {
            if node.as_deref().is_none_or(|n| node_matches(n, node_name, namespace)) {
                out.insert(name.clone(), (value.clone(), ParamSource::CommandLine));
            }
        }
        Ok(out)
    }

    /// Apply the remap rules to `topic` (as the node names it: relative like `cmd_vel` or absolute like
    /// `/tf`) for node `node_name` in `namespace`, returning the fully qualified name to use. The first
    /// matching rule wins, as in rcl.
    pub fn remap_topic(&self, topic: &str, node_name: &str, namespace: &str) -> String {
        let expanded = expand_name(topic, node_name, namespace);
        for r in &self.remaps {
            if r.node.as_deref().is_some_and(|n| !node_matches(n, node_name, namespace)) {
                continue;
            }
            if expand_name(&r.from, node_name, namespace) == expanded {
                return expand_name(&r.to, node_name, namespace);
            }
        }
        expanded
    }
}

/// Split `node:rest` into `(Some(node), rest)`; a plain `rest` gives `(None, rest)`.
fn split_node_qualifier(lhs: &str) -> (Option<String>, &str) {
    match lhs.split_once(':') {
        Some((n, rest)) if !n.is_empty() => (Some(n.to_string()), rest),
        _ => (None, lhs),
    }
}

/// Whether a node qualifier (`name`, `/ns/name`) refers to this node.
fn node_matches(qualifier: &str, node_name: &str, namespace: &str) -> bool {
    qualifier == node_name || qualifier == fully_qualified(node_name, namespace)
}

/// `/ns/name` (or `/name` in the root namespace).
pub fn fully_qualified(node_name: &str, namespace: &str) -> String {
    let ns = namespace.trim_end_matches('/');
    format!("{ns}/{node_name}")
}

/// Normalise a namespace to start with `/` and have no trailing `/` (except the root `/`).
pub fn normalise_namespace(ns: &str) -> String {
    let t = ns.trim_matches('/');
    if t.is_empty() {
        "/".to_string()
    } else {
        format!("/{t}")
    }
}

/// Expand a topic name to its fully qualified form, as rcl does: absolute names stay, `~/x` becomes
/// `/ns/node/x`, relative names are put in the node's namespace.
pub fn expand_name(name: &str, node_name: &str, namespace: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(rest) = name.strip_prefix("~/") {
        format!("{}/{rest}", fully_qualified(node_name, namespace))
    } else if name == "~" {
        fully_qualified(node_name, namespace)
    } else {
        let ns = namespace.trim_end_matches('/');
        format!("{ns}/{name}")
    }
}

/// Read the parameters that a ROS 2 params file gives to node `node_name` in `namespace`.
///
/// Top-level keys select nodes: `/**` (every node), `/**/name`, `name`, `/ns/name`, `ns/name`. Under each,
/// `ros__parameters` holds the values; nested maps flatten to dotted names (`a: {b: 1}` → `a.b`).
/// Sections for other nodes (a shared Nav2 params file has many) are skipped.
pub fn read_params_file(
    path: &Path,
    node_name: &str,
    namespace: &str,
) -> Result<Vec<(String, ParamValue)>, RosArgsError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| RosArgsError::ReadFile { path: path.to_path_buf(), source })?;
    parse_params_yaml(&text, node_name, namespace)
        .map_err(|reason| RosArgsError::BadFile { path: path.to_path_buf(), reason })
}

/// [`read_params_file`] on text.
pub fn parse_params_yaml(text: &str, node_name: &str, namespace: &str) -> Result<Vec<(String, ParamValue)>, String> {
    use serde_yaml_ng::Value;
    let doc: Value = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    let Value::Mapping(top) = doc else {
        return Err("the top level must be a map from node names to `ros__parameters`".into());
    };
    let fq = fully_qualified(node_name, namespace);
    let mut out = Vec::new();
    for (key, section) in top {
        let Some(key) = key.as_str() else {
            return Err(format!("top-level key {key:?} is not a node name"));
        };
        if !section_applies(key, node_name, &fq) {
            continue;
        }
        let Value::Mapping(section) = section else {
            return Err(format!("`{key}` must be a map containing `ros__parameters`"));
        };
        let Some(params) = section.get("ros__parameters") else {
            return Err(format!(
                "`{key}` has no `ros__parameters` key (ROS 2 params files need `{key}: {{ros__parameters: {{...}}}}`)"
            ));
        };
        flatten("", params, &mut out)?;
    }
    Ok(out)
}

fn section_applies(key: &str, node_name: &str, fq: &str) -> bool {
    if key == "/**" || key == node_name || key == fq || format!("/{key}") == fq {
        return true;
    }
    if let Some(tail) = key.strip_prefix("/**/") {
        return tail == node_name;
    }
    false
}

fn flatten(prefix: &str, v: &serde_yaml_ng::Value, out: &mut Vec<(String, ParamValue)>) -> Result<(), String> {
    match v {
        serde_yaml_ng::Value::Mapping(m) => {
            for (k, v) in m {
                let k = k.as_str().ok_or_else(|| format!("parameter name {k:?} is not a string"))?;
                let name = if prefix.is_empty() { k.to_string() } else { format!("{prefix}.{k}") };
                flatten(&name, v, out)?;
            }
            Ok(())
        }
        _ if prefix.is_empty() => Err("`ros__parameters` must be a map of parameter names to values".into()),
        other => {
            out.push((prefix.to_string(), ParamValue::from_yaml(other)));
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros_run_style_arguments() {
        let a = RosArgs::parse([
            "--foo",
            "--ros-args",
            "-p",
            "max_speed:=0.3",
            "--param",
            "base_frame:=base_footprint",
            "-r",
            "cmd_vel:=/robot/cmd_vel",
            "-r",
            "__node:=planner",
            "-r",
            "__ns:=/r1",
            "--params-file",
            "x.yaml",
            "--log-level",
            "debug",
            "--weird",
            "--",
            "tail",
        ])
        .unwrap();
        assert_eq!(a.user_args, ["--foo", "tail"]);
        assert_eq!(a.node_name.as_deref(), Some("planner"));
        assert_eq!(a.namespace.as_deref(), Some("/r1"));
        assert_eq!(a.params_files, [PathBuf::from("x.yaml")]);
        assert_eq!(a.param_overrides[0], (None, "max_speed".into(), ParamValue::Double(0.3)));
        assert_eq!(a.param_overrides[1].2, ParamValue::Str("base_footprint".into()));
        assert_eq!(a.remaps.len(), 1);
        assert_eq!(a.warnings.len(), 2, "{:?}", a.warnings);
    }

    #[test]
    fn malformed_known_flags_are_errors() {
        assert!(matches!(RosArgs::parse(["--ros-args", "-p"]), Err(RosArgsError::MissingValue { .. })));
        assert!(matches!(RosArgs::parse(["--ros-args", "-p", "x=1"]), Err(RosArgsError::BadAssignment { .. })));
    }

    #[test]
    fn cli_values_are_yaml_scalars() {
        assert_eq!(ParamValue::parse_cli("5"), ParamValue::Int(5));
        assert_eq!(ParamValue::parse_cli("5.5"), ParamValue::Double(5.5));
        assert_eq!(ParamValue::parse_cli("true"), ParamValue::Bool(true));
        assert_eq!(ParamValue::parse_cli("odom"), ParamValue::Str("odom".into()));
        assert_eq!(ParamValue::parse_cli("'1.0'"), ParamValue::Str("1.0".into()));
    }

    #[test]
    fn remaps_expand_like_rcl() {
        let a = RosArgs::parse([
            "--ros-args",
            "-r",
            "cmd_vel:=/robot/cmd_vel",
            "-r",
            "other:scan:=/x",
            "-r",
            "odom:=wheel_odom",
        ])
        .unwrap();
        assert_eq!(a.remap_topic("cmd_vel", "n", "/"), "/robot/cmd_vel");
        assert_eq!(a.remap_topic("scan", "n", "/"), "/scan", "rule for another node must not apply");
        assert_eq!(a.remap_topic("odom", "n", "/r1"), "/r1/wheel_odom");
        assert_eq!(a.remap_topic("/tf", "n", "/r1"), "/tf");
        assert_eq!(a.remap_topic("plan", "n", "/r1"), "/r1/plan");
    }

    #[test]
    fn params_yaml_sections_and_precedence() {
        let y = "
/**:
  ros__parameters:
    use_sim_time: true
    max_speed: 0.2
other_node:
  ros__parameters:
    max_speed: 9.0
/r1/planner:
  ros__parameters:
    max_speed: 0.4
    nested: {a: 1}
";
        let p = parse_params_yaml(y, "planner", "/r1").unwrap();
        let last_speed = p.iter().rev().find(|(k, _)| k == "max_speed").unwrap();
        assert_eq!(last_speed.1, ParamValue::Double(0.4));
        assert!(p.contains(&("nested.a".into(), ParamValue::Int(1))));
        assert!(p.contains(&("use_sim_time".into(), ParamValue::Bool(true))));
        assert!(parse_params_yaml("planner: {max_speed: 1}", "planner", "/").is_err());
    }
}
