//! `concrete-mps-node param get|set`: a ros2-client parameter client (like
//! `ros2 param get/set`) for the node's standard parameter services.

use std::time::{Duration, Instant};

use futures::future::{select, Either};
use ros2_client::qos::History;
use ros2_client::rcl_interfaces::{
    GetParametersRequest, GetParametersResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{
    Message, Name, NodeOptions, Parameter, ParameterValue, QosProfile, ServiceMapping,
    ServiceTypeName,
};

use crate::ros::RosNode;

/// `true`/`false`: Boolean; a number (`10`, `-1.5`, `nan`): Double (every
/// numeric parameter of the node is a double); anything else: String.
pub fn parse_value(text: &str) -> ParameterValue {
    if text == "true" || text == "false" {
        ParameterValue::Boolean(text == "true")
    } else if let Ok(d) = text.trim().parse::<f64>() {
        ParameterValue::Double(d)
    } else {
        ParameterValue::String(text.to_string())
    }
}

fn call<Req, Resp>(service: &str, ty: &str, request: Req, timeout: Duration) -> Result<Resp, String>
where
    Req: Message + Clone + 'static,
    Resp: Message + 'static,
{
    let mut ros = RosNode::new_named(
        &format!("concrete_mps_param_client_{}", std::process::id()),
        NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false),
    )?;
    let qos = QosProfile::publisher_default().history(History::KeepLast { depth: 1 });
    let name =
        Name::new(&format!("/{}", crate::ros::NODE_NAME), service).map_err(|e| format!("{e:?}"))?;
    let client = ros
        .node
        .create_client::<Req, Resp>(
            ServiceMapping::Enhanced,
            &name,
            &ServiceTypeName::new("rcl_interfaces", ty),
            qos.clone(),
            qos,
        )
        .map_err(|e| format!("cannot create client: {e:?}"))?;
    let t0 = Instant::now();
    // Wait for the server (discovery), with a timeout.
    let (tx, rx) = futures::channel::oneshot::channel::<()>();
    std::thread::spawn(move || {
        std::thread::sleep(timeout);
        let _ = tx.send(());
    });
    let found = futures::executor::block_on(async {
        let wait = Box::pin(client.wait_for_service(&ros.node));
        matches!(select(wait, rx).await, Either::Left(_))
    });
    if !found {
        return Err(format!(
            "no /{}/{service} service found within {timeout:?}",
            crate::ros::NODE_NAME
        ));
    }
    let id = client
        .send_request(request)
        .map_err(|e| format!("request: {e:?}"))?;
    while t0.elapsed() < timeout {
        match client.receive_response() {
            Ok(Some((rid, resp))) if rid == id => return Ok(resp),
            Ok(_) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => return Err(format!("response: {e:?}")),
        }
    }
    Err(format!(
        "no response from /{}/{service} within {timeout:?}",
        crate::ros::NODE_NAME
    ))
}

/// Print the value of each parameter, one `name=value` line each.
pub fn get(names: Vec<String>, timeout: Duration) -> Result<(), String> {
    let resp: GetParametersResponse = call(
        "get_parameters",
        "GetParameters",
        GetParametersRequest {
            names: names.clone(),
        },
        timeout,
    )?;
    for (n, v) in names.iter().zip(resp.values) {
        println!("{n}={:?}", ParameterValue::from(v));
    }
    Ok(())
}

/// Set one parameter; prints `successful=… reason=…` and fails when refused.
pub fn set(name: String, value: String, timeout: Duration) -> Result<(), String> {
    let request = SetParametersRequest {
        parameter: vec![Parameter {
            name: name.clone(),
            value: parse_value(&value),
        }
        .into()],
    };
    let resp: SetParametersResponse = call("set_parameters", "SetParameters", request, timeout)?;
    let r = resp.results.first().ok_or("empty response")?;
    println!("successful={} reason={}", r.successful, r.reason);
    if r.successful {
        Ok(())
    } else {
        Err(format!("{name} refused: {}", r.reason))
    }
}
