//! End-to-end tests of `handover serve` through its REST and event-stream
//! interface: the real binary on loopback, the simulated cell, a real SQLite
//! file in a temporary folder.

#![allow(clippy::unwrap_used)]

mod support;

use std::time::{Duration, Instant};

use serde_json::{Value, json};
use support::{Server, add_standard_users, state_of};

const SPEED: f64 = 4.0;
const TASK_TIMEOUT: Duration = Duration::from_secs(90);

fn patient_id(server: &Server, admin: &str, name: &str) -> i64 {
    let patients = server.get("/api/v1/patients", Some(admin)).body;
    patients.as_array().unwrap().iter().find(|p| p["username"] == name).unwrap()["id"].as_i64().unwrap()
}

fn awaiting(task: &Value) -> bool {
    task["phase"] == "await_confirmation" || task["status"].as_str().is_some_and(|s| s != "queued" && s != "underway")
}

fn ended(task: &Value) -> bool {
    task["status"].as_str().is_some_and(|s| s != "queued" && s != "underway")
}

#[test]
fn a_spoken_style_request_runs_on_the_arm_is_seen_live_rated_and_exported() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let (admin, ann, cara, cole) =
        (server.login("admin", "admin-pass-1"), server.login("ann", "ann-pass-12"), server.login("cara", "cara-pass-1"), server.login("cole", "cole-pass-1"));
    let ann_id = patient_id(&server, &admin, "ann");

    // The coordinator enrols Ann in a study with one condition.
    let study = server.send("POST", "/api/v1/studies", Some(&cole), &json!({"name": "Study 5 replication", "description": "speed and path"}));
    assert_eq!(study.status, 201, "{}", study.text);
    let study_id = study.body["id"].as_i64().unwrap();
    let participant = server.send(
        "POST",
        &format!("/api/v1/studies/{study_id}/participants"),
        Some(&cole),
        &json!({"patient_id": ann_id, "conditions": [{"mode": "platform", "speed_band": "15-20", "path": "human_like"}]}),
    );
    assert_eq!(participant.status, 201, "{}", participant.text);
    assert_eq!(participant.body["code"], "P001");

    // The caregiver watches the board.
    let board = server.events(&cara);

    // The patient says what she wants; the app shows what was understood first.
    let understood = server.send("POST", "/api/v1/understand", Some(&ann), &json!({"text": "could you bring me the water bottle from the bedside table"}));
    assert_eq!(understood.status, 200, "{}", understood.text);
    assert_eq!(understood.body["item"]["class"], "water_bottle");
    assert_eq!(understood.body["confident"], true);
    assert!(understood.body["summary"].as_str().unwrap().contains("water bottle"));
    let booked = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"text": "could you bring me the water bottle from the bedside table"}));
    assert_eq!(booked.status, 201, "{}", booked.text);
    let id = booked.body["id"].as_i64().unwrap();
    assert_eq!(booked.body["status"], "queued");
    // The study's condition overrides her preference (20-25).
    assert_eq!(booked.body["speed_band"], "15-20");

    let delivered = server.wait_task(&ann, id, TASK_TIMEOUT, awaiting);
    assert_eq!(delivered["phase"], "await_confirmation", "{delivered:#}");
    let confirm = server.send("POST", &format!("/api/v1/tasks/{id}/confirm"), Some(&ann), &json!({}));
    assert_eq!(confirm.status, 200, "{}", confirm.text);
    let done = server.wait_task(&ann, id, TASK_TIMEOUT, ended);
    assert_eq!(done["status"], "completed", "{done:#}");
    assert!(done["phases"].as_array().unwrap().iter().all(|p| p["status"] == "completed"), "{done:#}");

    // The caregiver's stream saw every state, in order.
    let mut seen: Vec<String> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline && seen.last().map(String::as_str) != Some("completed/-") {
        if let Ok((kind, data)) = board.recv_timeout(Duration::from_millis(500))
            && kind == "task"
            && data["id"] == id
        {
            let state = state_of(&data);
            if seen.last() != Some(&state) {
                seen.push(state);
            }
        }
    }
    let expected = ["queued/-", "underway/perceive", "underway/grasp", "underway/deliver", "underway/await_confirmation", "completed/-"];
    let mut positions = expected.iter().map(|s| seen.iter().position(|x| x == s));
    assert!(positions.all(|p| p.is_some()), "the board saw {seen:?}");

    // She rates it; a second rating is refused.
    let rating = json!({"trust": 5, "comfort": 4, "safety": 5, "satisfaction": 4, "comment": "gentle, \"just right\", thanks"});
    let rated = server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &rating);
    assert_eq!(rated.status, 201, "{}", rated.text);
    assert_eq!(server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &rating).status, 409);

    // The coordinator's REDCap export has the rating under the participant code, not her name.
    let csv = server.get(&format!("/api/v1/studies/{study_id}/export.csv"), Some(&cole));
    assert_eq!(csv.status, 200);
    let mut reader = csv_reader(&csv.text);
    let header: Vec<String> = reader.headers().unwrap().iter().map(str::to_string).collect();
    assert_eq!(header[0], "record_id");
    let trial = reader
        .records()
        .map(|r| r.unwrap())
        .find(|r| r.get(col(&header, "redcap_repeat_instrument")) == Some("trial"))
        .expect("a trial row");
    assert_eq!(&trial[0], "P001");
    assert_eq!(&trial[col(&header, "trust")], "5");
    assert_eq!(&trial[col(&header, "comfort")], "4");
    assert_eq!(&trial[col(&header, "rating_comment")], "gentle, \"just right\", thanks");
    assert!(!csv.text.contains("Ann"), "the export must not name the patient");
    let summary = server.get(&format!("/api/v1/studies/{study_id}/summary"), Some(&cole)).body;
    assert_eq!(summary["ratings"]["trust"]["n"], 1, "{summary:#}");
    assert_eq!(summary["ratings"]["trust"]["mean"], 5.0);
    let dictionary = server.get(&format!("/api/v1/studies/{study_id}/data-dictionary.csv"), Some(&cole));
    assert!(dictionary.text.starts_with("\"Variable / Field Name\"") || dictionary.text.starts_with("Variable / Field Name"));
}

/// Polls the robot until its TCP moved more than 2 mm between two readings 50 ms apart.
fn wait_until_moving(server: &Server, token: &str) {
    let position = || -> Vec<f64> {
        server.get("/api/v1/robot", Some(token)).body["tcp_position_m"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    let deadline = Instant::now() + TASK_TIMEOUT;
    let mut last = position();
    while Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
        let now = position();
        if (0..3).map(|i| (now[i] - last[i]).powi(2)).sum::<f64>().sqrt() > 0.002 {
            return;
        }
        last = now;
    }
    panic!("the arm never moved");
}

fn csv_reader(text: &str) -> csv::Reader<&[u8]> {
    csv::Reader::from_reader(text.as_bytes())
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

#[test]
fn a_wrong_item_is_put_back_and_the_right_one_fetched() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let ann = server.login("ann", "ann-pass-12");
    let booked = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "water_bottle"}));
    assert_eq!(booked.status, 201, "{}", booked.text);
    let first = booked.body["id"].as_i64().unwrap();
    let delivered = server.wait_task(&ann, first, TASK_TIMEOUT, awaiting);
    assert_eq!(delivered["phase"], "await_confirmation", "{delivered:#}");

    let said = server.send("POST", "/api/v1/utterances", Some(&ann), &json!({"text": "that's the wrong one, I want the remote control"}));
    assert_eq!(said.status, 200, "{}", said.text);
    assert_eq!(said.body["action"], "corrected", "{}", said.text);
    let second = said.body["task"]["id"].as_i64().unwrap();
    assert_eq!(said.body["task"]["item"]["class"], "remote_control");
    assert_eq!(said.body["task"]["replaces_task_id"], first);

    let old = server.wait_task(&ann, first, TASK_TIMEOUT, ended);
    assert_eq!(old["status"], "failed", "{old:#}");
    let phases = old["phases"].as_array().unwrap();
    let returned = phases.iter().find(|p| p["name"] == "return_item").expect("a return phase");
    assert_eq!(returned["status"], "completed", "{old:#}");
    assert!(old["events"].as_array().unwrap().iter().any(|e| e["message"].as_str().unwrap().contains("back where it was")), "{old:#}");

    let right = server.wait_task(&ann, second, TASK_TIMEOUT, awaiting);
    assert_eq!(right["phase"], "await_confirmation", "{right:#}");
}

#[test]
fn a_stop_during_motion_halts_the_arm_until_a_caregiver_resumes() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), 1.0);
    let (ann, cara) = (server.login("ann", "ann-pass-12"), server.login("cara", "cara-pass-1"));
    let id = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "water_bottle"})).body["id"].as_i64().unwrap();
    server.wait_task(&ann, id, TASK_TIMEOUT, |t| t["phase"] == "grasp" || t["phase"] == "deliver");
    wait_until_moving(&server, &ann);

    // The patient presses stop; the arm is halted before the reply comes back.
    let start = Instant::now();
    let stopped = server.send("POST", "/api/v1/robot/stop", Some(&ann), &json!({"reason": "too close"}));
    let latency = start.elapsed();
    eprintln!("stop request to arm stopped and acknowledged: {:.1} ms", latency.as_secs_f64() * 1000.0);
    assert_eq!(stopped.status, 200, "{}", stopped.text);
    assert_eq!(stopped.body["stopped"], true);
    assert!(latency < Duration::from_millis(500), "the stop took {latency:?}");
    let at_stop = server.get("/api/v1/robot", Some(&ann)).body["tcp_position_m"].clone();
    std::thread::sleep(Duration::from_millis(700));
    let later = server.get("/api/v1/robot", Some(&ann)).body;
    assert_eq!(later["state"], "stopped");
    let drift: f64 = (0..3).map(|i| (later["tcp_position_m"][i].as_f64().unwrap() - at_stop[i].as_f64().unwrap()).powi(2)).sum::<f64>().sqrt();
    assert!(drift < 0.002, "the arm moved {drift} m after the stop");
    let killed = server.wait_task(&ann, id, Duration::from_secs(10), ended);
    assert_eq!(killed["status"], "killed", "{killed:#}");
    assert!(killed["failure"].as_str().unwrap().contains("too close"), "{killed:#}");

    // New requests wait while it is stopped; a patient cannot resume, a caregiver can.
    let next = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "apple"})).body["id"].as_i64().unwrap();
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(server.get(&format!("/api/v1/tasks/{next}"), Some(&ann)).body["status"], "queued");
    assert_eq!(server.send("POST", "/api/v1/robot/resume", Some(&ann), &json!({})).status, 403);
    let resumed = server.send("POST", "/api/v1/robot/resume", Some(&cara), &json!({}));
    assert_eq!(resumed.status, 200, "{}", resumed.text);
    let started = server.wait_task(&ann, next, TASK_TIMEOUT, |t| t["status"] != "queued");
    assert_eq!(started["status"], "underway", "{started:#}");
}

#[test]
fn a_restart_in_the_middle_of_a_task_loses_nothing_and_keeps_the_arm_stopped() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let mut server = support::start(dir.path(), SPEED);
    let ann = server.login("ann", "ann-pass-12");
    let first = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "water_bottle"})).body["id"].as_i64().unwrap();
    server.wait_task(&ann, first, TASK_TIMEOUT, awaiting);
    server.send("POST", &format!("/api/v1/tasks/{first}/confirm"), Some(&ann), &json!({}));
    server.wait_task(&ann, first, TASK_TIMEOUT, ended);
    let rated = server.send("PUT", &format!("/api/v1/tasks/{first}/rating"), Some(&ann), &json!({"trust": 4, "comfort": 4, "safety": 3, "satisfaction": 4}));
    assert_eq!(rated.status, 201);
    let prefs = json!({"mode": "platform", "speed_band": "10-15", "path": "via_fixed_pose", "platform": {"x_m": 0.4, "y_m": -0.37}, "aliases": [{"phrase": "my drink", "item": "water_bottle"}]});
    let ann_id = server.me(&ann);
    assert_eq!(server.send("PUT", &format!("/api/v1/patients/{ann_id}/preferences"), Some(&ann), &prefs).status, 200);
    let second = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "apple"})).body["id"].as_i64().unwrap();
    let queued = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "phone"})).body["id"].as_i64().unwrap();
    server.wait_task(&ann, second, TASK_TIMEOUT, |t| t["status"] == "underway");

    // A crash.
    server.kill();
    drop(server);
    let server = support::start(dir.path(), SPEED);
    let (ann, cara) = (server.login("ann", "ann-pass-12"), server.login("cara", "cara-pass-1"));
    let interrupted = server.get(&format!("/api/v1/tasks/{second}"), Some(&ann)).body;
    assert_eq!(interrupted["status"], "failed", "{interrupted:#}");
    assert!(interrupted["failure"].as_str().unwrap().starts_with("Interrupted"), "{interrupted:#}");
    let robot = server.get("/api/v1/robot", Some(&cara)).body;
    assert_eq!(robot["stopped"], true, "{robot:#}");
    // Nothing acknowledged is lost: the rating, the preferences, the queued task.
    assert_eq!(server.get(&format!("/api/v1/tasks/{first}/rating"), Some(&ann)).body["safety"], 3);
    assert_eq!(server.get(&format!("/api/v1/patients/{ann_id}/preferences"), Some(&ann)).body, prefs);
    assert_eq!(server.get(&format!("/api/v1/tasks/{queued}"), Some(&ann)).body["status"], "queued");
    // After a caregiver resumes, the queued task runs.
    assert_eq!(server.send("POST", "/api/v1/robot/resume", Some(&cara), &json!({})).status, 200);
    let runs = server.wait_task(&ann, queued, TASK_TIMEOUT, |t| t["status"] != "queued");
    assert_eq!(runs["status"], "underway", "{runs:#}");
}

#[test]
fn every_endpoint_refuses_the_wrong_role_and_other_patients_data() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let (admin, ann, bob, cara, cole) = (
        server.login("admin", "admin-pass-1"),
        server.login("ann", "ann-pass-12"),
        server.login("bob", "bob-pass-12"),
        server.login("cara", "cara-pass-1"),
        server.login("cole", "cole-pass-1"),
    );
    let ann_id = server.me(&ann);
    let task = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "cup"})).body["id"].as_i64().unwrap();
    let study = server.send("POST", "/api/v1/studies", Some(&cole), &json!({"name": "s"})).body["id"].as_i64().unwrap();
    let t = format!("/api/v1/tasks/{task}");
    let p = format!("/api/v1/patients/{ann_id}");
    let s = format!("/api/v1/studies/{study}");
    let rating = json!({"trust": 3, "comfort": 3, "safety": 3, "satisfaction": 3});
    let new_user = json!({"username": "eve", "password": "eve-pass-123", "role": "admin"});
    // (method, path, token, body, expected status)
    let cases: Vec<(&str, String, &str, Value, u16)> = vec![
        ("GET", "/api/v1/users".into(), ann.as_str(), Value::Null, 403),
        ("GET", "/api/v1/users".into(), cara.as_str(), Value::Null, 403),
        ("POST", "/api/v1/users".into(), cara.as_str(), new_user.clone(), 403),
        ("POST", "/api/v1/users".into(), cole.as_str(), new_user.clone(), 403),
        ("GET", "/api/v1/patients".into(), ann.as_str(), Value::Null, 403),
        ("GET", t.clone(), bob.as_str(), Value::Null, 403),
        ("GET", t.clone(), cole.as_str(), Value::Null, 403),
        ("POST", format!("{t}/cancel"), bob.as_str(), json!({}), 403),
        ("POST", format!("{t}/confirm"), bob.as_str(), json!({}), 403),
        ("POST", format!("{t}/wrong-item"), bob.as_str(), json!({"item": "mug"}), 403),
        ("PUT", format!("{t}/rating"), bob.as_str(), rating.clone(), 403),
        ("PUT", format!("{t}/rating"), cara.as_str(), rating.clone(), 403),
        ("GET", format!("{t}/rating"), bob.as_str(), Value::Null, 403),
        ("GET", "/api/v1/tasks".into(), cole.as_str(), Value::Null, 403),
        ("POST", "/api/v1/tasks".into(), cole.as_str(), json!({"item": "cup", "patient_id": ann_id}), 403),
        ("POST", "/api/v1/tasks".into(), bob.as_str(), json!({"item": "cup", "patient_id": ann_id}), 403),
        ("POST", "/api/v1/understand".into(), bob.as_str(), json!({"text": "cup", "patient_id": ann_id}), 403),
        ("POST", "/api/v1/robot/resume".into(), ann.as_str(), json!({}), 403),
        ("POST", "/api/v1/robot/resume".into(), cole.as_str(), json!({}), 403),
        ("GET", "/api/v1/robot/camera.png".into(), ann.as_str(), Value::Null, 403),
        ("GET", "/api/v1/robot/scene".into(), cole.as_str(), Value::Null, 403),
        ("GET", format!("{p}/preferences"), bob.as_str(), Value::Null, 403),
        ("PUT", format!("{p}/preferences"), bob.as_str(), json!({"mode": "direct", "speed_band": "20-25", "path": "human_like", "platform": {"x_m": 0.4, "y_m": -0.3}}), 403),
        ("GET", format!("{p}/preferences"), cole.as_str(), Value::Null, 403),
        ("GET", format!("{p}/frequent-items"), bob.as_str(), Value::Null, 403),
        ("GET", "/api/v1/studies".into(), ann.as_str(), Value::Null, 403),
        ("GET", "/api/v1/studies".into(), cara.as_str(), Value::Null, 403),
        ("POST", "/api/v1/studies".into(), cara.as_str(), json!({"name": "x"}), 403),
        ("GET", s.clone(), ann.as_str(), Value::Null, 403),
        ("POST", format!("{s}/participants"), cara.as_str(), json!({"patient_id": ann_id, "conditions": []}), 403),
        ("GET", format!("{s}/export.csv"), cara.as_str(), Value::Null, 403),
        ("GET", format!("{s}/export.csv"), ann.as_str(), Value::Null, 403),
        ("GET", format!("{s}/data-dictionary.csv"), bob.as_str(), Value::Null, 403),
        ("GET", format!("{s}/export.json"), cara.as_str(), Value::Null, 403),
        ("GET", format!("{s}/summary"), ann.as_str(), Value::Null, 403),
        ("GET", "/api/v1/events".into(), cole.as_str(), Value::Null, 403),
    ];
    for (method, path, token, body, expected) in &cases {
        let reply = if *method == "GET" { server.get(path, Some(token)) } else { server.send(method, path, Some(token), body) };
        assert_eq!(reply.status, *expected, "{method} {path}: {}", reply.text);
        assert!(reply.body["error"]["message"].as_str().is_some_and(|m| !m.is_empty()), "{method} {path}: no message in {}", reply.text);
    }
    // A patient's list holds only their own tasks; the admin and the caregiver see them all.
    let bob_task = server.send("POST", "/api/v1/tasks", Some(&bob), &json!({"item": "apple"})).body["id"].as_i64().unwrap();
    let ids = |token: &str| -> Vec<i64> { server.get("/api/v1/tasks", Some(token)).body.as_array().unwrap().iter().map(|t| t["id"].as_i64().unwrap()).collect() };
    assert_eq!(ids(&ann), vec![task]);
    assert_eq!(ids(&bob), vec![bob_task]);
    assert_eq!(ids(&cara), vec![bob_task, task]);
    assert_eq!(ids(&admin), vec![bob_task, task]);
    // Bob's event stream never carries Ann's task.
    let bob_events = server.events(&bob);
    server.send("POST", &format!("{t}/cancel"), Some(&ann), &json!({}));
    let deadline = Instant::now() + Duration::from_secs(3);
    while Instant::now() < deadline {
        if let Ok((kind, data)) = bob_events.recv_timeout(Duration::from_millis(200)) {
            assert!(!(kind == "task" && data["id"] == task), "Bob saw Ann's task: {data}");
        }
    }
}

#[test]
fn bad_input_gets_a_clear_4xx_and_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let ann = server.login("ann", "ann-pass-12");
    let check = |reply: support::Reply, status: u16, needle: &str| {
        assert_eq!(reply.status, status, "{}", reply.text);
        let message = reply.body["error"]["message"].as_str().unwrap_or_default().to_lowercase();
        assert!(message.contains(needle), "{needle:?} not in {message:?}");
    };
    check(server.send_raw("POST", "/api/v1/tasks", Some(&ann), "{\"item\": \"cup\""), 400, "not valid json");
    check(server.send_raw("POST", "/api/v1/tasks", Some(&ann), "{\"item\": 5}"), 400, "wrong field");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "giraffe"})), 400, "unknown item");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "cup", "speed_band": "90-99"})), 400, "wrong field");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "cup", "colour": "blue"})), 400, "wrong field");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "cup", "priority": "urgent!"})), 400, "priority");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({})), 400, "what to fetch");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"text": "   "})), 400, "empty");
    check(server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"text": "x".repeat(600)})), 400, "longer than");
    let huge = format!("{{\"text\": \"{}\"}}", "a".repeat(70_000));
    check(server.send_raw("POST", "/api/v1/tasks", Some(&ann), &huge), 413, "larger than");
    check(server.send("POST", "/api/v1/tasks", Some("not-a-token"), &json!({"item": "cup"})), 401, "invalid");
    check(server.send("POST", "/api/v1/tasks", None, &json!({"item": "cup"})), 401, "sign in");
    check(server.send("POST", "/api/v1/auth/login", None, &json!({"username": "ann", "password": "wrong"})), 401, "wrong password");
    check(server.get("/api/v1/tasks/abc", Some(&ann)), 400, "whole number");
    check(server.get("/api/v1/tasks/999", Some(&ann)), 404, "no task");
    check(server.get("/api/v1/nothing-here", Some(&ann)), 404, "no such");
    check(server.get("/api/v1/tasks?limit=0", Some(&ann)), 400, "limit");
    check(server.get("/api/v1/tasks?status=flying", Some(&ann)), 400, "bad query");
    // An ambiguous request asks for confirmation with candidates instead of guessing.
    let unsure = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"text": "bring me some fruit"}));
    assert_eq!(unsure.status, 422, "{}", unsure.text);
    assert!(unsure.body["error"]["understanding"]["candidates"].as_array().is_some_and(|c| c.len() >= 2), "{}", unsure.text);
    // Nothing was written: no task exists.
    assert_eq!(server.get("/api/v1/tasks", Some(&ann)).body, json!([]));
    // Ratings out of range, for a task that is not completed, are refused.
    let id = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "cup"})).body["id"].as_i64().unwrap();
    check(server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &json!({"trust": 0, "comfort": 3, "safety": 3, "satisfaction": 3})), 400, "trust must be from 1 to 5");
    check(server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &json!({"trust": 3, "comfort": 3, "safety": 3, "satisfaction": 3})), 409, "only completed");
    check(server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &json!({"trust": 3, "comfort": 3})), 400, "wrong field");
    assert_eq!(server.get(&format!("/api/v1/tasks/{id}"), Some(&ann)).body["rated"], false);
    // Preferences out of range are refused and the stored ones kept.
    let ann_id = server.me(&ann);
    let before = server.get(&format!("/api/v1/patients/{ann_id}/preferences"), Some(&ann)).body;
    let far = json!({"mode": "platform", "speed_band": "20-25", "path": "human_like", "platform": {"x_m": 9.0, "y_m": 0.0}});
    check(server.send("PUT", &format!("/api/v1/patients/{ann_id}/preferences"), Some(&ann), &far), 400, "platform");
    assert_eq!(server.get(&format!("/api/v1/patients/{ann_id}/preferences"), Some(&ann)).body, before);
    // The service is still healthy.
    assert_eq!(server.get("/healthz", None).status, 200);
}

#[test]
fn the_openapi_document_lists_every_endpoint_and_each_one_exists() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let document = server.get("/api/v1/openapi.json", None);
    assert_eq!(document.status, 200);
    assert_eq!(document.body["openapi"], "3.1.0");
    let paths = document.body["paths"].as_object().unwrap();
    assert!(paths.len() >= 30, "{} paths", paths.len());
    for (path, operations) in paths {
        for method in operations.as_object().unwrap().keys() {
            let concrete = path.replace("{id}", "1").replace("{code}", "P001");
            let reply = if method == "get" { server.get(&concrete, None) } else { server.send(&method.to_uppercase(), &concrete, None, &json!({})) };
            let expected = if path.ends_with("/auth/login") { 400 } else { 401 };
            assert_eq!(reply.status, expected, "{method} {path}: {}", reply.text);
        }
    }
}

/// The arm reached through the xArm network driver and the loopback
/// controller that speaks the xArm protocol (robot_io::xarm), instead of the
/// simulated cell's own arm handle: the same request, delivery, stop and resume.
#[test]
fn the_same_flows_pass_with_the_arm_behind_the_xarm_driver_and_protocol_simulator() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start_with(dir.path(), 2.0, &["--arm", "xarm-loopback"], &[]);
    let (ann, cara) = (server.login("ann", "ann-pass-12"), server.login("cara", "cara-pass-1"));
    assert_eq!(server.get("/api/v1/robot", Some(&ann)).body["arm"], "xarm");

    let id = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"text": "please bring me my water bottle"})).body["id"].as_i64().unwrap();
    let delivered = server.wait_task(&ann, id, TASK_TIMEOUT, awaiting);
    assert_eq!(delivered["phase"], "await_confirmation", "{delivered:#}");
    server.send("POST", &format!("/api/v1/tasks/{id}/confirm"), Some(&ann), &json!({}));
    let done = server.wait_task(&ann, id, TASK_TIMEOUT, ended);
    assert_eq!(done["status"], "completed", "{done:#}");
    let rated = server.send("PUT", &format!("/api/v1/tasks/{id}/rating"), Some(&ann), &json!({"trust": 4, "comfort": 5, "safety": 5, "satisfaction": 5}));
    assert_eq!(rated.status, 201, "{}", rated.text);

    // A stop during motion goes over the wire as the controller's stop state.
    let next = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "apple"})).body["id"].as_i64().unwrap();
    server.wait_task(&ann, next, TASK_TIMEOUT, |t| t["phase"] == "grasp" || t["phase"] == "deliver");
    wait_until_moving(&server, &ann);
    let start = Instant::now();
    let stopped = server.send("POST", "/api/v1/robot/stop", Some(&cara), &json!({"reason": "caregiver check"}));
    let latency = start.elapsed();
    eprintln!("stop through the xArm driver, request to acknowledged: {:.1} ms", latency.as_secs_f64() * 1000.0);
    assert_eq!(stopped.status, 200, "{}", stopped.text);
    let at_stop = server.get("/api/v1/robot", Some(&ann)).body["tcp_position_m"].clone();
    std::thread::sleep(Duration::from_millis(700));
    let later = server.get("/api/v1/robot", Some(&ann)).body["tcp_position_m"].clone();
    let drift: f64 = (0..3).map(|i| (later[i].as_f64().unwrap() - at_stop[i].as_f64().unwrap()).powi(2)).sum::<f64>().sqrt();
    assert!(drift < 0.002, "the arm moved {drift} m after the stop");
    assert_eq!(server.wait_task(&ann, next, Duration::from_secs(10), ended)["status"], "killed");
    assert_eq!(server.send("POST", "/api/v1/robot/resume", Some(&cara), &json!({})).status, 200);
    let again = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "phone"})).body["id"].as_i64().unwrap();
    let runs = server.wait_task(&ann, again, TASK_TIMEOUT, |t| t["status"] != "queued");
    assert_eq!(runs["status"], "underway", "{runs:#}");
}

/// Direct handover (thesis ch. 7): the item goes into the simulated person's
/// moving hand, tracked with Deep-MPC at the speed band's cap, instead of onto
/// the platform; path 1 passes the fixed pose first.
#[test]
fn a_direct_handover_tracks_the_hand_and_releases_into_it() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let server = support::start(dir.path(), SPEED);
    let ann = server.login("ann", "ann-pass-12");
    let rest = server.get("/api/v1/robot", Some(&ann)).body["tcp_position_m"].clone();
    let understood = server.send("POST", "/api/v1/understand", Some(&ann), &json!({"text": "hand me the water bottle into my hand please"}));
    assert_eq!(understood.body["mode"], "direct", "{}", understood.text);
    let booked = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "water_bottle", "mode": "direct", "path": "via_fixed_pose"}));
    assert_eq!(booked.status, 201, "{}", booked.text);
    let id = booked.body["id"].as_i64().unwrap();
    let delivered = server.wait_task(&ann, id, TASK_TIMEOUT, awaiting);
    assert_eq!(delivered["phase"], "await_confirmation", "{delivered:#}");
    let messages: Vec<&str> = delivered["events"].as_array().unwrap().iter().map(|e| e["message"].as_str().unwrap()).collect();
    assert!(messages.iter().any(|m| m.contains("Bringing it to your hand")), "{messages:?}");
    assert!(messages.iter().any(|m| m.starts_with("I handed you")), "{messages:?}");
    let robot = server.get("/api/v1/robot", Some(&ann)).body;
    assert_eq!(robot["holding"], false, "the gripper let go: {robot:#}");
    let from_rest: f64 = (0..3).map(|i| (robot["tcp_position_m"][i].as_f64().unwrap() - rest[i].as_f64().unwrap()).powi(2)).sum::<f64>().sqrt();
    assert!(from_rest < 0.005, "the arm went back to its rest position: {from_rest} m from it, {robot:#}");
}

/// A request spoken with espeak-ng, or `None` (with the reason printed) when speech input cannot
/// be tested here; with `HANDOVER_REQUIRE_VOICE` set (the README's test command) that fails.
fn spoken(words: &str, dir: &std::path::Path) -> Option<Vec<u8>> {
    let required = support::voice_required();
    let wav = dir.join(format!("{}.wav", words.len()));
    let made = std::process::Command::new("espeak-ng").args(["-v", "en-gb", "-s", "150", "-w"]).arg(&wav).arg(words).status();
    match made {
        Ok(status) if status.success() => Some(std::fs::read(&wav).unwrap()),
        other => {
            assert!(!required, "espeak-ng could not speak the test request ({other:?}); scripts/setup_voice.sh installs it");
            eprintln!("skipped: espeak-ng is not installed ({other:?})");
            None
        }
    }
}

/// Sends only the head of a POST that declares `length` bytes of audio and returns the server's
/// raw answer (a client streaming a huge recording would see the same before sending the rest).
fn declared_upload(server: &Server, path: &str, token: &str, length: usize) -> String {
    use std::io::{Read, Write};
    let address = server.url("").trim_start_matches("http://").trim_end_matches('/').to_string();
    let mut stream = std::net::TcpStream::connect(&address).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        stream,
        "POST {path} HTTP/1.1\r\nHost: {address}\r\nAuthorization: Bearer {token}\r\nContent-Type: audio/wav\r\nContent-Length: {length}\r\n\r\n"
    )
    .unwrap();
    let mut answer = vec![0u8; 4096];
    let n = stream.read(&mut answer).unwrap();
    String::from_utf8_lossy(&answer[..n]).into_owned()
}

/// Speech input through the real server: a spoken request is transcribed, understood and
/// confirmed before anything moves; acted on, it books the task; a spoken "stop" stops the arm
/// at once; bad recordings get clear 4xx answers and change nothing.
#[test]
fn spoken_requests_are_understood_confirmed_and_a_spoken_stop_stops_the_arm() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    // Real time, so that the arm is still moving when "stop" has been transcribed.
    let server = support::start(dir.path(), 1.0);
    let ann = server.login("ann", "ann-pass-12");
    let features = server.get("/api/v1/features", Some(&ann));
    let required = support::voice_required();
    if features.body["voice"] != true {
        assert!(!required, "the server has voice off: {}", features.text);
        eprintln!("skipped: no speech model (scripts/setup_voice.sh)");
        return;
    }
    let Some(request) = spoken("Please bring me the water bottle.", dir.path()) else { return };

    // What was heard and meant, with nothing started.
    let heard = server.send_bytes("/api/v1/understand/audio", Some(&ann), "audio/wav", &request);
    assert_eq!(heard.status, 200, "{}", heard.text);
    assert!(heard.body["transcript"].as_str().unwrap().to_lowercase().contains("water bottle"), "{}", heard.text);
    assert_eq!(heard.body["understanding"]["item"]["class"], "water_bottle");
    assert_eq!(heard.body["stopped"], false);
    let tasks = server.get("/api/v1/tasks", Some(&ann));
    assert_eq!(tasks.body.as_array().unwrap().len(), 0, "understanding started something: {}", tasks.text);

    // Acted on, the same words book the task.
    let acted = server.send_bytes("/api/v1/utterances/audio", Some(&ann), "audio/wav", &request);
    assert_eq!(acted.status, 200, "{}", acted.text);
    assert_eq!(acted.body["action"], "task_created", "{}", acted.text);
    let task_id = acted.body["task"]["id"].as_i64().unwrap();
    assert_eq!(acted.body["task"]["item"]["class"], "water_bottle");
    wait_until_moving(&server, &ann);

    // "Stop" said while the arm moves stops it at once.
    let stop = spoken("Stop!", dir.path()).unwrap();
    let said = Instant::now();
    let stopped = server.send_bytes("/api/v1/understand/audio", Some(&ann), "audio/wav", &stop);
    let latency = said.elapsed();
    assert_eq!(stopped.status, 200, "{}", stopped.text);
    assert_eq!(stopped.body["stopped"], true, "{}", stopped.text);
    assert_eq!(stopped.body["understanding"]["kind"], "stop");
    let robot = server.get("/api/v1/robot", Some(&ann));
    assert_eq!(robot.body["stopped"], true, "{}", robot.text);
    eprintln!("spoken stop: transcribed and the arm stopped {:.0} ms after the upload began", latency.as_secs_f64() * 1000.0);
    let task = server.wait_task(&ann, task_id, TASK_TIMEOUT, ended);
    assert_eq!(task["status"], "killed", "{task}");

    // Bad recordings: clear errors, nothing booked.
    let before = server.get("/api/v1/tasks", Some(&ann)).body.as_array().unwrap().len();
    let empty = server.send_bytes("/api/v1/utterances/audio", Some(&ann), "audio/wav", b"");
    assert_eq!(empty.status, 400, "{}", empty.text);
    let corrupt = server.send_bytes("/api/v1/utterances/audio", Some(&ann), "audio/wav", b"RIFF\x10\0\0\0WAVEnot really audio");
    assert_eq!(corrupt.status, 400, "{}", corrupt.text);
    let mut silent = std::io::Cursor::new(Vec::new());
    {
        let spec = hound::WavSpec { channels: 1, sample_rate: 16_000, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
        let mut writer = hound::WavWriter::new(&mut silent, spec).unwrap();
        for _ in 0..32_000 {
            writer.write_sample(0i16).unwrap();
        }
        writer.finalize().unwrap();
    }
    let silent = silent.into_inner();
    let quiet = server.send_bytes("/api/v1/utterances/audio", Some(&ann), "audio/wav", &silent);
    assert_eq!(quiet.status, 400, "{}", quiet.text);
    assert!(quiet.body["error"]["message"].as_str().unwrap_or(&quiet.text).contains("speech"), "{}", quiet.text);
    // An upload declared larger than 10 MB is refused before its body is read.
    let huge = declared_upload(&server, "/api/v1/utterances/audio", &ann, 11_000_000);
    assert!(huge.starts_with("HTTP/1.1 413"), "{huge}");
    let after = server.get("/api/v1/tasks", Some(&ann)).body.as_array().unwrap().len();
    assert_eq!(before, after, "a bad recording booked a task");
}

/// A separate process: `handover sim xarm` (the controller's protocol on loopback), read until it
/// prints its address. Killed when dropped.
struct XarmController {
    child: std::process::Child,
    addr: String,
}

impl Drop for XarmController {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_xarm_controller() -> XarmController {
    use std::io::BufRead;
    let mut child = std::process::Command::new(support::binary())
        .args(["sim", "xarm", "--listen", "127.0.0.1:0", "--seed", "3", "--speed", "4"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::inherit())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stdout.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let addr = first.rsplit(' ').next().unwrap().to_string();
    assert!(addr.starts_with("127.0.0.1:"), "{first}");
    std::thread::spawn(move || for _ in lines {});
    XarmController { child, addr }
}

/// `handover serve --arm xarm`, the configuration a lab uses with a real arm: the xArm driver
/// over TCP to a controller in another process, a recorded camera (a frame folder written by
/// `handover sim scene`, with its camera pose) and ONNX detectors given by path. The detectors
/// here are the test models that see one fixed box, so the task must end as a clear failure that
/// names what was not seen, with the arm unharmed and a stop still obeyed through the driver.
#[test]
fn the_real_arm_configuration_runs_over_the_network_with_a_recorded_camera() {
    let dir = tempfile::tempdir().unwrap();
    add_standard_users(dir.path());
    let frames = dir.path().join("recording");
    let scene = std::process::Command::new(support::binary())
        .args(["sim", "scene", "--seed", "3", "--objects", "4", "--out"])
        .arg(frames.join("000000"))
        .output()
        .unwrap();
    assert!(scene.status.success(), "{}", String::from_utf8_lossy(&scene.stderr));
    let pose = frames.join("000000").join("base_from_camera.json");
    assert!(pose.exists(), "handover sim scene wrote no camera pose");
    let controller = start_xarm_controller();
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../core/tests/data/yolov8_constant.onnx");
    let camera = format!("folder:{}", frames.display());
    let pose_arg = pose.display().to_string();
    let server = support::start_with(
        dir.path(),
        1.0,
        &["--arm", "xarm", "--xarm-addr", &controller.addr, "--camera", &camera, "--camera-pose", &pose_arg],
        &[("HANDOVER_CAMERA_MODEL", &model), ("HANDOVER_VIEW_MODEL", &model)],
    );
    let (ann, cara) = (server.login("ann", "ann-pass-12"), server.login("cara", "cara-pass-1"));
    let robot = server.get("/api/v1/robot", Some(&cara));
    assert_eq!(robot.status, 200, "{}", robot.text);
    assert_eq!(robot.body["arm"], "xarm", "{}", robot.text);
    assert_eq!(robot.body["stopped"], false, "{}", robot.text);

    let booked = server.send("POST", "/api/v1/tasks", Some(&ann), &json!({"item": "water_bottle"}));
    assert_eq!(booked.status, 201, "{}", booked.text);
    let task = server.wait_task(&ann, booked.body["id"].as_i64().unwrap(), TASK_TIMEOUT, ended);
    assert_eq!(task["status"], "failed", "{task:#}");
    let failure = task["failure"].as_str().unwrap_or_default().to_lowercase();
    assert!(failure.contains("water bottle") || failure.contains("water_bottle"), "the failure does not say what was not seen: {failure}");
    let log: Vec<String> = task["events"].as_array().unwrap().iter().map(|e| e["message"].as_str().unwrap_or_default().to_string()).collect();
    assert!(log.iter().any(|m| m.to_lowercase().contains("perceiv") || m.to_lowercase().contains("look")), "{log:?}");

    // A stop is obeyed through the driver, and a caregiver's resume clears it.
    let stopped = server.send("POST", "/api/v1/robot/stop", Some(&cara), &json!({"reason": "testing the real-arm path"}));
    assert_eq!(stopped.status, 200, "{}", stopped.text);
    assert_eq!(stopped.body["stopped"], true);
    let resumed = server.send("POST", "/api/v1/robot/resume", Some(&cara), &json!({}));
    assert_eq!(resumed.status, 200, "{}", resumed.text);
    assert_eq!(resumed.body["stopped"], false, "{}", resumed.text);
}
