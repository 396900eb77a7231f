//! `GET /v1/sessions/{id}/biases`: the gyro bias estimates over the walk, thinned, ending at
//! the final estimates the metrics report; the owner's only; 409 for results stored before
//! the series was kept, until the session is reprocessed.

use crate::common::{Server, accepted, problem, short_walk};
use reqwest::StatusCode;
use serde_json::Value;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_series_ends_at_the_final_estimates_and_is_thinned() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = accepted(server.upload(&key, "", short_walk()).await).await;
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "done", "{s}");
    let b = server
        .get_json(&format!("/v1/sessions/{id}/biases"), &key, StatusCode::OK)
        .await;
    let t = floats(&b["t"]);
    let samples = s["metrics"]["samples"].as_u64().unwrap() as usize;
    let stride = b["stride"].as_u64().unwrap() as usize;
    assert!(stride.is_power_of_two(), "{stride}");
    // Every stride-th sample, and the last.
    assert_eq!(
        t.len(),
        samples.div_ceil(stride) + usize::from(!(samples - 1).is_multiple_of(stride))
    );
    assert!((1000..=2000).contains(&t.len()), "{} rows", t.len());
    assert!(t.windows(2).all(|w| w[0] < w[1]), "walk time increases");
    // The same instants as the trajectory's points at the same stride.
    let traj = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory?every={stride}"),
            &key,
            StatusCode::OK,
        )
        .await;
    let pt: Vec<f64> = traj["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["t"].as_f64().unwrap())
        .collect();
    assert_eq!(t, pt);
    let (bias, sigma) = (&b["gyro_bias_deg_s"], &b["gyro_bias_sigma_deg_s"]);
    assert_eq!(bias.as_array().unwrap().len(), t.len());
    assert_eq!(sigma.as_array().unwrap().len(), t.len());
    let last = t.len() - 1;
    assert_eq!(
        floats(&bias[last]),
        floats(&s["metrics"]["gyro_bias_deg_s"])
    );
    assert_eq!(
        floats(&sigma[last]),
        floats(&s["metrics"]["gyro_bias_sigma_deg_s"])
    );
    for k in 0..t.len() {
        assert!(floats(&sigma[k]).iter().all(|x| *x > 0.0), "row {k}");
    }
    // The filter learns: stances observe tilt, hence the x and y biases, whose 1σ shrinks
    // over the walk (the z bias is not observed without rotation: field notes, 1).
    for a in 0..2 {
        assert!(floats(&sigma[last])[a] < floats(&sigma[0])[a], "axis {a}");
    }

    let other = server.key("mallory");
    let resp = server
        .get(&format!("/v1/sessions/{id}/biases"), Some(&other))
        .await
        .unwrap();
    problem(resp, StatusCode::NOT_FOUND).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn results_from_before_the_series_answer_409_until_reprocessed() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = accepted(server.upload(&key, "", short_walk()).await).await;
    server.wait(&key, &id).await;
    // As a database migrated from before the column holds it.
    crate::store::file::forget_biases(&server.db).await;
    let path = format!("/v1/sessions/{id}/biases");
    let p = problem(
        server.get(&path, Some(&key)).await.unwrap(),
        StatusCode::CONFLICT,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("reprocess"), "{p}");
    let resp = server
        .client
        .post(server.url(&format!("/v1/sessions/{id}/reprocess")))
        .bearer_auth(&key)
        .json(&serde_json::json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        resp.status(),
        StatusCode::ACCEPTED,
        "{}",
        resp.text().await.unwrap()
    );
    server.wait(&key, &id).await;
    server.get_json(&path, &key, StatusCode::OK).await;
}
