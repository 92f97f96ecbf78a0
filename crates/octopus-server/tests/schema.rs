//! Every protocol type, serialized by the server's own serde types, is valid
//! against `protocol/schema/*.json`; and the schemas are strict enough to
//! reject obvious mistakes.

mod common;

use common::{assert_valid, half_action, load_schema, ok_data, TestServer};
use octopus_protocol::encoding::{Encoding, Observation, Observations};
use octopus_protocol::Command;
use octopus_protocol::{
    encode_observation, ActionData, AutoresetMode, BatchActions, BatchObserveReply,
    BatchResetReply, BatchResetRequest, BatchSpecReply, BatchStepInfo, BatchStepReply,
    BatchStepRequest, Empty, HelloRequest, Id, MakeRequest, ObserveReply, Reply, ReplyBody,
    Request, ResetReply, ResetRequest, SceneRef, Seed, SetStateRequest, SpecReply, StateReply,
    StepReply, StepRequest,
};
use octopus_server::{ErrorCode, ProtoError};
use octopus_sim::{Env, ResetOptions, Scene};
use serde_json::{json, Value};

fn to_value<T: serde::Serialize>(t: &T) -> Value {
    serde_json::to_value(t).expect("serialize")
}

/// A reply as it goes on the wire.
fn wire(reply: &Reply) -> Value {
    serde_json::from_slice(&reply.to_line()).expect("reply line is JSON")
}

fn env() -> Env {
    Env::new(Scene::builtin("food").expect("food")).expect("env")
}

#[test]
fn every_request_type_matches_the_schema() {
    let schema = load_schema("request.schema.json");
    let mut e = env();
    e.reset(Some(1), &ResetOptions::default()).expect("reset");
    let n = e.spec().action_space.shape.iter().product::<usize>();
    let scene_json: Value =
        serde_json::from_str(&Scene::builtin("target").expect("scene").to_json_string())
            .expect("scene JSON");
    let Value::Object(scene_map) = scene_json else {
        panic!("scene is not an object")
    };

    let commands = vec![
        Command::Hello(HelloRequest {
            protocol: 1,
            client: Some("t".into()),
            token: Some("s3cret".into()),
            agent: Some("curl-bot".into()),
        }),
        Command::Hello(HelloRequest {
            protocol: 1,
            client: None,
            token: None,
            agent: None,
        }),
        Command::Make(MakeRequest::default()),
        Command::Make(MakeRequest {
            scene: Some(SceneRef::Name("food".into())),
            overrides: Some([("pressure".to_string(), 12.0)].into_iter().collect()),
            clamp_actions: Some(true),
            record: Some(false),
            ..Default::default()
        }),
        Command::Make(MakeRequest {
            scene: Some(SceneRef::Inline(scene_map)),
            ..Default::default()
        }),
        Command::Reset(ResetRequest::default()),
        Command::Reset(ResetRequest {
            seed: Some(Seed(u64::MAX)),
            options: Some(ResetOptions {
                base_angle: Some(0.1),
                ..Default::default()
            }),
            mask: None,
        }),
        Command::Step(StepRequest {
            action: vec![json!(0.5); n].into(),
        }),
        Command::Step(StepRequest {
            action: ActionData::Base64(Encoding::F64.pack(std::iter::once(&[0.5; 3][..]))),
        }),
        Command::Observe(Empty {}),
        Command::GetState(Empty {}),
        Command::SetState(SetStateRequest { state: e.state() }),
        Command::Spec(Empty {}),
        Command::Close(Empty {}),
        Command::Make(MakeRequest {
            count: Some(8),
            autoreset: Some(AutoresetMode::Disabled),
            ..Default::default()
        }),
        Command::Make(MakeRequest {
            count: Some(8),
            autoreset: Some(AutoresetMode::SameStep),
            encoding: Some(Encoding::F32),
            ..Default::default()
        }),
        Command::Make(MakeRequest {
            encoding: Some(Encoding::F64),
            ..Default::default()
        }),
        Command::Make(MakeRequest {
            scene: Some(SceneRef::Name("legacy-food".into())),
            schedule: Some(octopus_sim::Schedule::SymplecticEuler75),
            ..Default::default()
        }),
        Command::BatchReset(BatchResetRequest {
            seeds: vec![Some(Seed(1)), None],
            options: None,
            mask: None,
        }),
        Command::BatchReset(BatchResetRequest {
            seeds: vec![Some(Seed(1)), None],
            options: None,
            mask: Some(vec![true, false]),
        }),
        Command::Reset(ResetRequest {
            seed: Some(Seed(4)),
            options: None,
            mask: Some(vec![false, true]),
        }),
        Command::BatchStep(BatchStepRequest {
            actions: BatchActions::Arrays(vec![json!(vec![0.5; n]), json!(vec![0.0; n])]),
        }),
        Command::BatchStep(BatchStepRequest {
            actions: BatchActions::Base64(Encoding::F64.pack(std::iter::once(&[0.5; 4][..]))),
        }),
    ];
    for (i, command) in commands.into_iter().enumerate() {
        let name = command.name();
        let request = Request {
            id: Id::new(json!(i)),
            command,
        };
        let v = to_value(&request);
        assert_valid(&schema, &v, name);
        // The server parses what the types serialize.
        let line = v.to_string();
        let parsed = Request::parse(&line).unwrap_or_else(|e| panic!("{name}: {e:?}"));
        assert_eq!(parsed.command.name(), name);
        assert_eq!(to_value(&parsed), v, "{name} round trip");
    }
    // The request schema is strict.
    for bad in [
        json!({"type": "fly"}),
        json!({"type": "hello"}),
        json!({"type": "hello", "data": {"protocol": 1}, "extra": 1}),
        json!({"type": "step", "data": {"action": ["half"]}}),
        json!({"type": "reset", "data": {"seed": -1}}),
        json!({"type": "observe", "data": {"x": 1}}),
        json!({"id": [1], "type": "close"}),
        json!({"type": "make", "data": {"autoreset": "next_step"}}),
        json!({"type": "make", "data": {"count": 0}}),
        json!({"type": "reset", "data": {"seed": 1, "seeds": [1]}}),
        json!({"type": "step", "data": {"action": [0.5], "actions": [[0.5]]}}),
        json!({"type": "step", "data": {}}),
        json!({"type": "step", "data": {"action": "not base64!"}}),
        json!({"type": "make", "data": {"encoding": "f16"}}),
        json!({"type": "reset", "data": {"mask": [1, 0]}}),
    ] {
        assert!(!schema.is_valid(&bad), "schema accepted {bad}");
    }
}

#[test]
fn every_reply_type_matches_the_schema() {
    let schema = load_schema("reply.schema.json");
    let mut e = env();
    let info = e.reset(Some(3), &ResetOptions::default()).expect("reset");
    let n = e.spec().action_space.shape.iter().product::<usize>();
    let out = e.step(&vec![0.5; n]).expect("step");
    let config = octopus_server::Config::default();
    let limits = octopus_protocol::LimitsInfo {
        max_line_bytes: octopus_server::limits::MAX_LINE_BYTES,
        max_compartments: config.max_compartments,
        max_food: config.max_food,
        max_targets: config.max_targets,
        max_connections: config.max_connections,
        idle_timeout_s: config.idle_timeout_s(),
        max_batch: config.max_batch,
    };
    let bodies = vec![
        ReplyBody::Hello(octopus_protocol::HelloReply {
            server: "octopus-arm".into(),
            version: octopus_protocol::SERVER_VERSION.into(),
            protocol: 1,
            session: 1,
            scenes: vec!["food".into()],
            default_scene: "food".into(),
            capabilities: vec!["spec".into()],
            limits,
        }),
        ReplyBody::Make(SpecReply {
            spec: e.spec().clone(),
            encoding: None,
        }),
        ReplyBody::Make(SpecReply {
            spec: e.spec().clone(),
            encoding: Some(Encoding::F64),
        }),
        ReplyBody::Spec(SpecReply {
            spec: e.spec().clone(),
            encoding: None,
        }),
        ReplyBody::Reset(ResetReply {
            observation: e.observation().to_vec().into(),
            info,
            recording: Some("session-000001-1-episode-0001.jsonl".into()),
            recording_error: None,
        }),
        ReplyBody::Step(StepReply {
            observation: e.observation().to_vec().into(),
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            info: out.info.clone(),
            recording_error: Some("recording to x failed".into()),
        }),
        // A non-finite reward is written as null and still valid.
        ReplyBody::Step(StepReply {
            observation: vec![0.0].into(),
            reward: f64::NAN,
            terminated: true,
            truncated: false,
            info: out.info.clone(),
            recording_error: None,
        }),
        ReplyBody::Observe(ObserveReply {
            observation: e.observation().to_vec().into(),
        }),
        ReplyBody::Observe(ObserveReply {
            observation: Encoding::F32.observation_of(e.observation()),
        }),
        ReplyBody::GetState(StateReply { state: e.state() }),
        ReplyBody::SetState(Empty {}),
        ReplyBody::Close(Empty {}),
        ReplyBody::BatchMake(BatchSpecReply {
            spec: e.spec().clone(),
            count: 2,
            autoreset: AutoresetMode::NextStep,
            encoding: None,
        }),
        ReplyBody::BatchMake(BatchSpecReply {
            spec: e.spec().clone(),
            count: 2,
            autoreset: AutoresetMode::SameStep,
            encoding: Some(Encoding::F64),
        }),
        ReplyBody::BatchSpec(BatchSpecReply {
            spec: e.spec().clone(),
            count: 2,
            autoreset: AutoresetMode::Disabled,
            encoding: None,
        }),
        ReplyBody::BatchReset(BatchResetReply {
            observations: Observations::Rows(vec![
                encode_observation(e.observation())
                    .expect("encode");
                2
            ]),
            infos: vec![Some(info); 2],
        }),
        ReplyBody::BatchReset(BatchResetReply {
            observations: Encoding::F64
                .observations([e.observation(), e.observation()].into_iter())
                .expect("encode"),
            infos: vec![Some(info), None],
        }),
        ReplyBody::BatchStep(BatchStepReply {
            observations: Observations::Rows(vec![
                encode_observation(e.observation())
                    .expect("encode");
                2
            ]),
            rewards: vec![out.reward, f64::NAN],
            terminated: vec![false, true],
            truncated: vec![false, false],
            infos: vec![
                BatchStepInfo {
                    step: out.info.clone(),
                    autoreset: None,
                    final_observation: None,
                },
                BatchStepInfo {
                    step: out.info.clone(),
                    autoreset: Some(info),
                    final_observation: None,
                },
            ],
        }),
        // same_step with the compact encoding.
        ReplyBody::BatchStep(BatchStepReply {
            observations: Encoding::F64
                .observations([e.observation(), e.observation()].into_iter())
                .expect("encode"),
            rewards: vec![out.reward, out.reward],
            terminated: vec![false, true],
            truncated: vec![false, false],
            infos: vec![
                BatchStepInfo {
                    step: out.info.clone(),
                    autoreset: None,
                    final_observation: None,
                },
                BatchStepInfo {
                    step: out.info.clone(),
                    autoreset: Some(info),
                    final_observation: Some(Observation::Array(e.observation().to_vec())),
                },
            ],
        }),
        ReplyBody::BatchObserve(BatchObserveReply {
            observations: Encoding::Json
                .observations([e.observation(), e.observation()].into_iter())
                .expect("encode"),
        }),
        ReplyBody::BatchObserve(BatchObserveReply {
            observations: Encoding::F32
                .observations([e.observation(), e.observation()].into_iter())
                .expect("encode"),
        }),
    ];
    for body in bodies {
        for id in [
            None,
            Id::new(json!("x")),
            Id::new(json!(7)),
            Id::new(Value::Null),
        ] {
            let v = wire(&Reply::ok(id, body.clone()));
            assert_valid(&schema, &v, &v["type"].to_string());
        }
    }
    for &code in ErrorCode::ALL {
        let v = wire(&Reply::error(
            Id::new(json!(1)),
            ProtoError::new(code, "why"),
        ));
        assert_valid(&schema, &v, code.as_str());
        assert_eq!(v["error"]["code"], code.as_str());
        let v = wire(&Reply::error(None, ProtoError::new(code, "why")));
        assert_valid(&schema, &v, code.as_str());
    }
    // The reply schema is strict.
    for bad in [
        json!({"type": "close", "data": {}, "error": {"code": "busy", "message": "m"}}),
        json!({"error": {"code": "nope", "message": "m"}}),
        json!({"type": "observe", "data": {"observation": [null]}}),
        json!({"type": "close"}),
        json!({"type": "make", "data": {"spec": {}, "count": 2}}),
        json!({"type": "observe", "data": {"observation": "AAA"}}),
        json!({"type": "observe", "data": {"observations": ["AAAAAAAA8D8="]}}),
        json!({"type": "step", "data": {"observations": [], "rewards": [], "terminated": [],
            "truncated": [], "infos": [{"elapsed_steps": 1, "eaten": [], "targets_hit": [], "reason": null}]}}),
    ] {
        assert!(!schema.is_valid(&bad), "schema accepted {bad}");
    }
}

/// Replies of a real session, including errors, are valid too.
#[tokio::test]
async fn live_replies_match_the_schema() {
    let schema = load_schema("reply.schema.json");
    let server = TestServer::default().await;
    let mut c = server.connect().await;
    let mut replies = vec![
        c.request(json!({"type": "hello", "data": {"protocol": 1}}))
            .await,
    ];
    for scene in octopus_sim::BUILTIN_SCENES {
        replies.push(
            c.request(json!({"id": scene, "type": "make", "data": {"scene": scene}}))
                .await,
        );
    }
    let spec = ok_data(replies.last().expect("reply"), "make")["spec"].clone();
    for req in [
        json!({"type": "observe"}),
        json!({"type": "reset", "data": {"seed": 9}}),
        json!({"type": "step", "data": {"action": half_action(&spec)}}),
        json!({"type": "get_state"}),
        json!({"type": "spec"}),
        json!({"type": "step", "data": {"action": []}}),
        json!({"type": "nope"}),
        json!({"type": "close"}),
    ] {
        replies.push(c.request(req).await);
    }
    for r in &replies {
        assert_valid(&schema, r, &r.to_string());
    }
    server.shutdown().await;
}
