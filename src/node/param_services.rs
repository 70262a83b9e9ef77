//! The node's ROS 2 parameter services, which `ros2 param`, rqt and launch tooling call:
//! `get_parameters`, `get_parameter_types`, `list_parameters`, `describe_parameters`, `set_parameters`
//! and `set_parameters_atomically`, under the node's fully qualified name.
//!
//! Served here rather than by ros2-client because ros2-client 0.12 starts its own parameter services with
//! Fast DDS's service mapping whatever the RMW (`ServiceMapping::Enhanced` is fixed in `Node::spinner`).
//! Under `RMW_IMPLEMENTATION=rmw_cyclonedds_cpp` a `ros2 param get` then got no answer: Cyclone puts a
//! request header in front of the payload, which the Fast DDS layout does not expect. These services use
//! the node's mapping ([`super::dds_env`]), like the `follow_path` action.
//!
//! Every parameter is read once at start-up ([`super::params`]). A set request that would change a value
//! is refused with the reason and a hint, so it fails like a read-only parameter and does not appear to
//! work. Setting the value a parameter already has succeeds, because launch tools re-apply whole files.
//! [`ParamTable`] holds the answers and does no I/O, so the unit tests below cover it; [`ParamServices`] is the
//! DDS edge.

use super::params::NodeParams;
use futures::StreamExt;
use log::warn;
use ros2_client::parameters::raw;
use ros2_client::rcl_interfaces::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest, GetParameterTypesResponse,
    GetParametersRequest, GetParametersResponse, ListParametersRequest, ListParametersResponse, ListParametersResult,
    SetParametersAtomicallyResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{CreateResult, Name, Node, ParameterValue, QosProfile, Server, ServiceMapping, ServiceTypeName};

/// The parameters as the services report them: name, start-up value and description, in the order
/// `ros2 param list` shows them.
#[derive(Debug, Clone)]
pub struct ParamTable {
    entries: Vec<(String, ParameterValue, &'static str)>,
}

impl ParamTable {
    /// The table for `values` (name → start-up value), described by [`NodeParams::specs`].
    pub fn new(values: impl IntoIterator<Item = (String, ParameterValue)>) -> Self {
        let specs = NodeParams::specs();
        let doc = |name: &str| specs.iter().find(|s| s.name == name).map_or("", |s| s.doc);
        let mut entries: Vec<_> = values.into_iter().map(|(k, v)| (k.clone(), v, doc(&k))).collect();
        entries.sort_by_key(|(k, _, _)| specs.iter().position(|s| s.name == k).unwrap_or(usize::MAX));
        ParamTable { entries }
    }

    /// The value and description of `name`.
    fn find(&self, name: &str) -> Option<(&ParameterValue, &'static str)> {
        self.entries.iter().find(|(k, _, _)| k == name).map(|(_, v, doc)| (v, *doc))
    }

    /// `GetParameters`: the values of `names`, in order; an unknown name gets `PARAMETER_NOT_SET`, as in rclcpp.
    pub fn get(&self, names: &[String]) -> Vec<raw::ParameterValue> {
        names
            .iter()
            .map(|n| raw::ParameterValue::from(self.find(n).map_or(ParameterValue::NotSet, |(v, _)| v.clone())))
            .collect()
    }

    /// `GetParameterTypes`: `rcl_interfaces/ParameterType` codes of `names` (`NOT_SET` for unknown names).
    pub fn types(&self, names: &[String]) -> Vec<u8> {
        self.get(names).into_iter().map(|v| v.ptype).collect()
    }

    /// `ListParameters`: every name, or those under one of `prefixes` (equal to it or below `prefix.`),
    /// with at most `depth` dot-separated levels below the prefix (0 = no limit, rclcpp's DEPTH_RECURSIVE).
    pub fn list(&self, prefixes: &[String], depth: u64) -> ListParametersResult {
        let levels = |rest: &str| if rest.is_empty() { 0 } else { rest.matches('.').count() as u64 + 1 };
        let within = |rest: &str| depth == 0 || levels(rest) <= depth;
        let names = self
            .entries
            .iter()
            .map(|(k, _, _)| k)
            .filter(|k| {
                if prefixes.is_empty() {
                    depth == 0 || (k.matches('.').count() as u64) < depth
                } else {
                    prefixes
                        .iter()
                        .any(|p| k.as_str() == p.as_str() || k.strip_prefix(&format!("{p}.")).is_some_and(within))
                }
            })
            .cloned()
            .collect();
        ListParametersResult { names, prefixes: vec![] }
    }

    /// `DescribeParameters`: type, description and `read_only` (all are start-up parameters).
    pub fn describe(&self, names: &[String]) -> Vec<raw::ParameterDescriptor> {
        names
            .iter()
            .map(|n| {
                let (ptype, description, read_only) = match self.find(n) {
                    Some((v, doc)) => (raw::ParameterValue::from(v.clone()).ptype, doc.to_string(), true),
                    None => (raw::ParameterType::NOT_SET, "not a parameter of this node".to_string(), false),
                };
                raw::ParameterDescriptor {
                    name: n.clone(),
                    r#type: ptype,
                    description,
                    additional_constraints: "read once at start-up: set it in the params file or with -p and restart"
                        .to_string(),
                    read_only,
                    dynamic_typing: false,
                    floating_point_range: vec![],
                    integer_range: vec![],
                }
            })
            .collect()
    }

    /// `SetParameters`, one parameter: succeeds only when it leaves the value as it is.
    pub fn set(&self, p: &raw::Parameter) -> raw::SetParametersResult {
        let wanted = ParameterValue::from(p.value.clone());
        let (successful, reason) = match self.find(&p.name) {
            Some((v, _)) if *v == wanted => (true, String::new()),
            Some(_) => (
                false,
                format!(
                    "{} is read once at start-up; set it in the params file or with `-p {}:=…` and restart the node",
                    p.name, p.name
                ),
            ),
            None => (false, format!("{} is not a parameter of this node", p.name)),
        };
        raw::SetParametersResult { successful, reason }
    }

    /// `SetParametersAtomically`: all or nothing, so the first refusal answers for the whole request.
    pub fn set_atomically(&self, ps: &[raw::Parameter]) -> raw::SetParametersResult {
        ps.iter()
            .map(|p| self.set(p))
            .find(|r| !r.successful)
            .unwrap_or(raw::SetParametersResult { successful: true, reason: String::new() })
    }
}

/// The six servers, created on the node with its service mapping.
pub struct ParamServices {
    get: Server<GetParametersRequest, GetParametersResponse>,
    types: Server<GetParameterTypesRequest, GetParameterTypesResponse>,
    list: Server<ListParametersRequest, ListParametersResponse>,
    describe: Server<DescribeParametersRequest, DescribeParametersResponse>,
    set: Server<SetParametersRequest, SetParametersResponse>,
    set_atomically: Server<SetParametersRequest, SetParametersAtomicallyResponse>,
}

impl ParamServices {
    /// Create the services under `node`'s name with `mapping`, and rclcpp's service QoS `qos`.
    pub fn create(node: &mut Node, mapping: ServiceMapping, qos: QosProfile) -> CreateResult<Self> {
        let fqn = node.fully_qualified_name();
        let name_and_type = |service: &str, ty: &str| {
            let name = Name::new(&fqn, service).map_err(|e| ros2_client::CreateError::BadParameter {
                reason: format!("parameter service name {fqn}/{service}: {e:?}"),
            })?;
            Ok::<_, ros2_client::CreateError>((name, ServiceTypeName::new("rcl_interfaces", ty)))
        };
        let (n_get, t_get) = name_and_type("get_parameters", "GetParameters")?;
        let (n_types, t_types) = name_and_type("get_parameter_types", "GetParameterTypes")?;
        let (n_list, t_list) = name_and_type("list_parameters", "ListParameters")?;
        let (n_desc, t_desc) = name_and_type("describe_parameters", "DescribeParameters")?;
        let (n_set, t_set) = name_and_type("set_parameters", "SetParameters")?;
        let (n_atom, t_atom) = name_and_type("set_parameters_atomically", "SetParametersAtomically")?;
        Ok(ParamServices {
            get: node.create_server(mapping, &n_get, &t_get, qos.clone(), qos.clone())?,
            types: node.create_server(mapping, &n_types, &t_types, qos.clone(), qos.clone())?,
            list: node.create_server(mapping, &n_list, &t_list, qos.clone(), qos.clone())?,
            describe: node.create_server(mapping, &n_desc, &t_desc, qos.clone(), qos.clone())?,
            set: node.create_server(mapping, &n_set, &t_set, qos.clone(), qos.clone())?,
            set_atomically: node.create_server(mapping, &n_atom, &t_atom, qos.clone(), qos)?,
        })
    }

    /// Answer requests until the node stops. A malformed request or a failed reply is logged and skipped.
    ///
    /// Besides waking on each request, the loop polls every request stream once a second, so a request
    /// that became readable without waking this task is still answered, a second late. This is a defence,
    /// not a proven fix: once in about 30 loaded test runs a `get_parameters` long after discovery got no
    /// reply, and the cause was not found.
    pub async fn serve(self, table: ParamTable) {
        let mut get = self.get.receive_request_stream();
        let mut types = self.types.receive_request_stream();
        let mut list = self.list.receive_request_stream();
        let mut describe = self.describe.receive_request_stream();
        let mut set = self.set.receive_request_stream();
        let mut set_atomically = self.set_atomically.receive_request_stream();
        macro_rules! reply {
            ($server:expr, $what:literal, $request:expr, |$req:ident| $answer:expr) => {
                match $request {
                    Ok((id, $req)) => {
                        if let Err(e) = $server.async_send_response(id, $answer).await {
                            warn!(concat!($what, ": sending the reply failed: {:?}"), e);
                        }
                    }
                    Err(e) => warn!(concat!($what, ": a malformed request was ignored: {:?}"), e),
                }
            };
        }
        loop {
            futures::select! {
                r = get.select_next_some() => reply!(self.get, "get_parameters", r,
                    |req| GetParametersResponse { values: table.get(&req.names) }),
                r = types.select_next_some() => reply!(self.types, "get_parameter_types", r,
                    |req| GetParameterTypesResponse { values: table.types(&req.names) }),
                r = list.select_next_some() => reply!(self.list, "list_parameters", r,
                    |req| ListParametersResponse { result: table.list(&req.prefixes, req.depth) }),
                r = describe.select_next_some() => reply!(self.describe, "describe_parameters", r,
                    |req| DescribeParametersResponse { values: table.describe(&req.names) }),
                r = set.select_next_some() => reply!(self.set, "set_parameters", r,
                    |req| SetParametersResponse { results: req.parameter.iter().map(|p| table.set(p)).collect() }),
                r = set_atomically.select_next_some() => reply!(self.set_atomically, "set_parameters_atomically", r,
                    |req| SetParametersAtomicallyResponse { result: table.set_atomically(&req.parameter) }),
                _ = futures::FutureExt::fuse(tokio::time::sleep(REPOLL)) => {}
                complete => break,
            }
        }
    }
}

/// How often [`ParamServices::serve`] polls its request streams without being woken.
const REPOLL: std::time::Duration = std::time::Duration::from_secs(1);

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> ParamTable {
        ParamTable::new([
            ("use_sim_time".to_string(), ParameterValue::Boolean(false)),
            ("max_speed".to_string(), ParameterValue::Double(0.4)),
            ("model_path".to_string(), ParameterValue::String("m.safetensors".into())),
            ("nested.a".to_string(), ParameterValue::Double(1.0)),
            ("nested.deep.b".to_string(), ParameterValue::Double(2.0)),
        ])
    }
    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }
    fn param(name: &str, v: ParameterValue) -> raw::Parameter {
        raw::Parameter { name: name.into(), value: v.into() }
    }

    #[test]
    fn get_and_types_answer_in_request_order_with_not_set_for_unknown_names() {
        let t = table();
        let v = t.get(&names(&["max_speed", "nope", "model_path"]));
        assert_eq!(v.len(), 3);
        assert_eq!((v[0].ptype, v[0].double_value), (raw::ParameterType::DOUBLE, 0.4));
        assert_eq!(v[1].ptype, raw::ParameterType::NOT_SET);
        assert_eq!((v[2].ptype, v[2].string_value.as_str()), (raw::ParameterType::STRING, "m.safetensors"));
        assert_eq!(
            t.types(&names(&["use_sim_time", "nope"])),
            vec![raw::ParameterType::BOOL, raw::ParameterType::NOT_SET]
        );
    }

    #[test]
    fn list_follows_declaration_order_prefixes_and_depth() {
        let t = table();
        // Declared names first, in NodeParams::specs order; names the specs do not know come last.
        let all = t.list(&[], 0).names;
        assert_eq!(all[..3], names(&["model_path", "max_speed", "use_sim_time"])[..]);
        assert_eq!(all.len(), 5);
        assert_eq!(t.list(&[], 1).names.len(), 3, "depth 1 without prefixes: only top-level names");
        assert_eq!(t.list(&names(&["nested"]), 0).names, names(&["nested.a", "nested.deep.b"]));
        assert_eq!(t.list(&names(&["nested"]), 1).names, names(&["nested.a"]));
        assert_eq!(t.list(&names(&["max_speed"]), 0).names, names(&["max_speed"]));
        assert!(t.list(&names(&["max"]), 0).names.is_empty(), "a prefix matches whole name segments only");
    }

    #[test]
    fn describe_gives_type_doc_and_read_only() {
        let d = table().describe(&names(&["max_speed", "nope"]));
        assert_eq!(d[0].r#type, raw::ParameterType::DOUBLE);
        assert!(d[0].description.contains("m/s"), "{}", d[0].description);
        assert!(d[0].read_only);
        assert_eq!(d[1].r#type, raw::ParameterType::NOT_SET);
        assert!(!d[1].read_only);
    }

    #[test]
    fn set_refuses_changes_with_the_reason_and_accepts_the_current_value() {
        let t = table();
        assert!(t.set(&param("max_speed", ParameterValue::Double(0.4))).successful);
        let r = t.set(&param("max_speed", ParameterValue::Double(0.3)));
        assert!(!r.successful);
        assert!(r.reason.contains("-p max_speed:=") && r.reason.contains("restart"), "{}", r.reason);
        let r = t.set(&param("nope", ParameterValue::Double(1.0)));
        assert!(!r.successful && r.reason.contains("not a parameter"), "{}", r.reason);
        let r = t.set_atomically(&[
            param("max_speed", ParameterValue::Double(0.4)),
            param("use_sim_time", ParameterValue::Boolean(true)),
        ]);
        assert!(!r.successful && r.reason.starts_with("use_sim_time"), "{}", r.reason);
        assert!(t.set_atomically(&[param("use_sim_time", ParameterValue::Boolean(false))]).successful);
    }
}
