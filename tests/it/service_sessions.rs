//! Uploads through the real server: the metrics equal the CLI's, the trajectory and its
//! GeoJSON, one owner's sessions hidden from another, bad walks named by their line.

use crate::common;

use common::{SHORT_WALK, Server, cli_json, problem, short_walk};
use reqwest::StatusCode;
use serde_json::Value;

/// Non-default settings, given to the service as query parameters and to the CLI as flags:
/// the same names, so the same numbers.
const QUERY: &str = "latitude_deg=51.5&longitude_deg=-0.12&height_m=30&heading_deg=15\
                     &name=office%20loop&device=xio-ngimu";
const FLAGS: [&str; 6] = [
    "--latitude-deg",
    "51.5",
    "--height-m",
    "30",
    "--heading-deg",
    "15",
];

fn cli_metrics() -> Value {
    cli_json(SHORT_WALK, &FLAGS)
}

async fn upload_done(server: &Server, key: &str) -> (String, Value) {
    let resp = server.upload(key, QUERY, short_walk()).await;
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    let location = resp
        .headers()
        .get("location")
        .and_then(|v| v.to_str().ok())
        .expect("Location header")
        .to_string();
    let created: Value = resp.json().await.expect("session JSON");
    assert_eq!(created["status"], "queued");
    let id = created["id"].as_str().expect("id").to_string();
    assert_eq!(location, format!("/v1/sessions/{id}"));
    let done = server.wait(key, &id).await;
    (id, done)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn upload_gives_the_clis_metrics_trajectory_and_geojson() {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, s) = upload_done(&server, &key).await;
    assert_eq!(s["status"], "done", "{s}");
    assert_eq!(s["metrics"], cli_metrics(), "service and CLI disagree");
    assert_eq!(s["name"], "office loop");
    assert_eq!(s["device"], "xio-ngimu");
    assert_eq!(s["settings"]["latitude_deg"], 51.5);
    assert_eq!(s["settings"]["rotation"], "auto");
    assert!(
        s["started_at"].is_string() && s["finished_at"].is_string(),
        "{s}"
    );
    let samples = s["metrics"]["samples"].as_u64().expect("samples");

    // Every sample, then thinned; the first point is the start, at the start point.
    let all = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory"),
            &key,
            StatusCode::OK,
        )
        .await;
    let points = all["points"].as_array().expect("points");
    assert_eq!(points.len() as u64, samples);
    let p0 = &points[0];
    for k in ["t", "north", "east", "down", "lat", "lon", "height"] {
        assert!(p0[k].is_f64(), "point member {k}: {p0}");
    }
    // The first estimate is the aligned start: within a millimetre of the origin.
    const START_TOL_M: f64 = 1e-3;
    assert!(p0["north"].as_f64().unwrap().abs() < START_TOL_M, "{p0}");
    assert!((p0["lat"].as_f64().unwrap() - 51.5).abs() < 1e-7, "{p0}");
    assert!((p0["lon"].as_f64().unwrap() + 0.12).abs() < 1e-7, "{p0}");
    let thin = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory?every=100"),
            &key,
            StatusCode::OK,
        )
        .await;
    let n = thin["points"].as_array().expect("points").len() as u64;
    // Every 100th sample plus the last one.
    assert_eq!(
        n,
        samples.div_ceil(100) + u64::from((samples - 1) % 100 != 0)
    );
    assert_eq!(thin["points"].as_array().unwrap().last(), points.last());

    // GeoJSON, by its own path and by Accept.
    let resp = server
        .get(&format!("/v1/sessions/{id}/trajectory.geojson"), Some(&key))
        .await
        .expect("request");
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.headers()["content-type"], "application/geo+json");
    let text = resp.text().await.expect("GeoJSON");
    // georust's parser, a GeoJSON validator: it refuses a document RFC 7946 does not allow
    // (wrong member types, a position of fewer than two numbers, a bad geometry type).
    let parsed: geojson::GeoJson = text.parse().expect("georust accepts the GeoJSON");
    let geojson::GeoJson::FeatureCollection(fc) = parsed else {
        panic!("not a FeatureCollection");
    };
    assert!(
        fc.foreign_members.is_none(),
        "no crs or other foreign members"
    );
    assert!(matches!(
        fc.features[0].geometry.as_ref().map(|g| &g.value),
        Some(geojson::GeometryValue::LineString { .. })
    ));
    let geo: Value = serde_json::from_str(&text).expect("JSON");
    check_geojson(
        &geo,
        samples,
        s["metrics"]["steps"].as_u64().expect("steps"),
    );
    let by_accept: Value = server
        .client
        .get(server.url(&format!("/v1/sessions/{id}/trajectory")))
        .bearer_auth(&key)
        .header("accept", "application/geo+json")
        .send()
        .await
        .expect("request")
        .json()
        .await
        .expect("GeoJSON");
    assert_eq!(by_accept, geo);
    server.stop().await;
}

async fn body(server: &Server, key: &str, path: &str) -> (String, Vec<u8>) {
    let resp = server.get(path, Some(key)).await.expect("request");
    assert_eq!(resp.status(), StatusCode::OK, "GET {path}");
    let ct = resp.headers()["content-type"].to_str().unwrap().to_string();
    (ct, resp.bytes().await.expect("body").to_vec())
}

/// A trajectory is rendered once and then served from memory, or, with no room for it,
/// streamed in chunks as it is written: the bytes are the same each way, and a reprocess
/// or a delete is never answered from the memory of the run before.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trajectory_bodies_are_the_same_cached_or_streamed() {
    let cached = Server::start().await;
    let streamed = Server::start_with(|c| c.trajectory_cache_bytes = 0).await;
    let (ka, kb) = (cached.key("alice"), streamed.key("alice"));
    let (ia, sa) = upload_done(&cached, &ka).await;
    let (ib, _) = upload_done(&streamed, &kb).await;
    let samples = sa["metrics"]["samples"].as_u64().unwrap();
    for path in [
        "trajectory",
        "trajectory?every=7",
        "trajectory.geojson",
        "trajectory.geojson?every=1000000000",
    ] {
        let first = body(&cached, &ka, &format!("/v1/sessions/{ia}/{path}")).await;
        let again = body(&cached, &ka, &format!("/v1/sessions/{ia}/{path}")).await;
        let other = body(&streamed, &kb, &format!("/v1/sessions/{ib}/{path}")).await;
        assert_eq!(first, again, "{path}: cached copy differs");
        // The two servers' sessions differ only in their ids.
        let other = String::from_utf8(other.1).unwrap().replace(&ib, &ia);
        assert_eq!(
            String::from_utf8(first.1.clone()).unwrap(),
            other,
            "{path}: streamed copy differs"
        );
        let v: Value = serde_json::from_slice(&first.1).expect("JSON");
        if path.contains("geojson") {
            let _: geojson::GeoJson = String::from_utf8(first.1)
                .unwrap()
                .parse()
                .expect("GeoJSON");
            if path.ends_with("1000000000") {
                // The first and the last sample: still a LineString.
                assert_eq!(
                    v["features"][0]["geometry"]["coordinates"]
                        .as_array()
                        .unwrap()
                        .len(),
                    2
                );
            }
        } else if path == "trajectory" {
            assert_eq!(v["points"].as_array().unwrap().len() as u64, samples);
        }
    }
    // With Accept-Encoding: gzip, the same bytes compressed (and `q=0` refuses it).
    for path in ["trajectory", "trajectory.geojson"] {
        let plain = body(&cached, &ka, &format!("/v1/sessions/{ia}/{path}"))
            .await
            .1;
        for (accept, gzipped) in [
            ("gzip", true),
            ("br, gzip;q=0.5", true),
            ("gzip;q=0", false),
        ] {
            let resp = cached
                .client
                .get(cached.url(&format!("/v1/sessions/{ia}/{path}")))
                .bearer_auth(&ka)
                .header("accept-encoding", accept)
                .send()
                .await
                .unwrap();
            assert!(
                resp.headers()["vary"]
                    .to_str()
                    .unwrap()
                    .contains("accept-encoding")
            );
            let encoding = resp
                .headers()
                .get("content-encoding")
                .map(|v| v.to_str().unwrap().to_string());
            let bytes = resp.bytes().await.unwrap().to_vec();
            if gzipped {
                assert_eq!(encoding.as_deref(), Some("gzip"), "{accept}");
                let mut out = Vec::new();
                std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&bytes[..]), &mut out)
                    .unwrap();
                assert_eq!(out, plain, "{path}: gzip of a different body");
                assert!(
                    bytes.len() * 2 < plain.len(),
                    "{} of {}",
                    bytes.len(),
                    plain.len()
                );
            } else {
                assert_eq!(encoding, None);
                assert_eq!(bytes, plain);
            }
        }
    }
    // Reprocessed without smoothing: a new track, not the remembered one.
    let before = body(&cached, &ka, &format!("/v1/sessions/{ia}/trajectory")).await;
    let resp = cached
        .client
        .post(cached.url(&format!("/v1/sessions/{ia}/reprocess")))
        .bearer_auth(&ka)
        .json(&serde_json::json!({"no_smoothing": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), StatusCode::ACCEPTED);
    cached.wait(&ka, &ia).await;
    let after = body(&cached, &ka, &format!("/v1/sessions/{ia}/trajectory")).await;
    assert_ne!(before.1, after.1);
    assert_eq!(
        cached
            .delete(&format!("/v1/sessions/{ia}"), &ka)
            .await
            .unwrap()
            .status(),
        StatusCode::NO_CONTENT
    );
    let gone = cached
        .get(&format!("/v1/sessions/{ia}/trajectory"), Some(&ka))
        .await
        .unwrap();
    assert_eq!(gone.status(), StatusCode::NOT_FOUND);
    cached.stop().await;
    streamed.stop().await;
}

/// RFC 7946: a FeatureCollection; the path a LineString of [lon, lat, height] positions
/// (§3.1.1: longitude first), one Point per footfall, no `crs` (§4).
fn check_geojson(geo: &Value, samples: u64, steps: u64) {
    assert_eq!(geo["type"], "FeatureCollection");
    assert!(geo.get("crs").is_none());
    let features = geo["features"].as_array().expect("features");
    let path = &features[0];
    assert_eq!(path["type"], "Feature");
    assert_eq!(path["geometry"]["type"], "LineString");
    let line = path["geometry"]["coordinates"]
        .as_array()
        .expect("coordinates");
    assert_eq!(line.len() as u64, samples);
    for pos in line.iter().step_by(97) {
        let pos = pos.as_array().expect("position");
        assert_eq!(pos.len(), 3);
        let (lon, lat) = (pos[0].as_f64().unwrap(), pos[1].as_f64().unwrap());
        // A 24 m walk from (51.5, -0.12): longitude near -0.12, latitude near 51.5; swapped
        // they would be far out.
        assert!(
            (lon + 0.12).abs() < 1e-3 && (lat - 51.5).abs() < 1e-3,
            "{pos:?}"
        );
    }
    let footfalls: Vec<&Value> = features[1..].iter().collect();
    // The initial standstill is footfall 0; `steps` counts them all.
    assert_eq!(footfalls.len() as u64, steps);
    for (i, f) in footfalls.iter().enumerate() {
        assert_eq!(f["type"], "Feature");
        assert_eq!(f["geometry"]["type"], "Point");
        assert_eq!(f["properties"]["kind"], "footfall");
        assert_eq!(f["properties"]["index"], i as u64);
        assert!(f["properties"]["t"].is_f64());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_key_sees_nothing_of_the_first() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let (id, _) = upload_done(&server, &alice).await;

    for path in [
        format!("/v1/sessions/{id}"),
        format!("/v1/sessions/{id}/raw"),
        format!("/v1/sessions/{id}/trajectory"),
        format!("/v1/sessions/{id}/trajectory.geojson"),
    ] {
        let theirs = problem(
            server.get(&path, Some(&bob)).await.expect("request"),
            StatusCode::NOT_FOUND,
        )
        .await;
        let missing_path = path.replace(&id, "0000000000000000000000000000");
        let missing = problem(
            server
                .get(&missing_path, Some(&bob))
                .await
                .expect("request"),
            StatusCode::NOT_FOUND,
        )
        .await;
        // Exactly as for a session that does not exist, the id aside.
        assert_eq!(
            theirs["detail"].as_str().unwrap().replace(&id, "ID"),
            missing["detail"]
                .as_str()
                .unwrap()
                .replace("0000000000000000000000000000", "ID")
        );
    }
    let list = server.get_json("/v1/sessions", &bob, StatusCode::OK).await;
    assert_eq!(list["sessions"], Value::Array(vec![]));
    let list = server
        .get_json("/v1/sessions", &alice, StatusCode::OK)
        .await;
    assert_eq!(list["sessions"][0]["id"], id.as_str());
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn list_is_newest_first_in_pages_and_filters_by_status_and_device() {
    let server = Server::start().await;
    let key = server.key("alice");
    // Three uploads refused by the job (no standstill in two lines), so they finish at once.
    let walk = b"t,ax,ay,az,gx,gy,gz\n0,0,0,9.8,0,0,0\n0.01,0,0,9.8,0,0,0\n".to_vec();
    let mut ids = Vec::new();
    for device in ["left", "right", "left"] {
        let resp = server
            .upload(&key, &format!("device={device}"), walk.clone())
            .await;
        assert_eq!(resp.status(), StatusCode::ACCEPTED);
        let v: Value = resp.json().await.expect("JSON");
        ids.push(v["id"].as_str().expect("id").to_string());
    }
    for id in &ids {
        server.wait(&key, id).await;
    }
    let page1 = server
        .get_json("/v1/sessions?limit=2", &key, StatusCode::OK)
        .await;
    let got: Vec<&str> = page1["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap())
        .collect();
    assert_eq!(got, [ids[2].as_str(), ids[1].as_str()]);
    let cursor = page1["next_cursor"].as_str().expect("a next page");
    let page2 = server
        .get_json(
            &format!("/v1/sessions?limit=2&cursor={cursor}"),
            &key,
            StatusCode::OK,
        )
        .await;
    assert_eq!(page2["sessions"][0]["id"], ids[0].as_str());
    assert_eq!(page2["sessions"].as_array().unwrap().len(), 1);
    assert!(page2["next_cursor"].is_null());
    let failed = server
        .get_json("/v1/sessions?status=failed", &key, StatusCode::OK)
        .await;
    assert_eq!(failed["sessions"].as_array().unwrap().len(), 3);
    let done = server
        .get_json("/v1/sessions?status=done", &key, StatusCode::OK)
        .await;
    assert_eq!(done["sessions"].as_array().unwrap().len(), 0);
    let left = server
        .get_json("/v1/sessions?device=left", &key, StatusCode::OK)
        .await;
    let got: Vec<&str> = left["sessions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["id"].as_str().unwrap())
        .collect();
    assert_eq!(got, [ids[2].as_str(), ids[0].as_str()]);
    let none = server
        .get_json("/v1/sessions?device=left&name=x", &key, StatusCode::OK)
        .await;
    assert_eq!(none["sessions"], Value::Array(vec![]));
    let bad = server
        .get("/v1/sessions?status=finished", Some(&key))
        .await
        .expect("request");
    let p = problem(bad, StatusCode::BAD_REQUEST).await;
    assert!(p["detail"].as_str().unwrap().contains("status"), "{p}");
    server.stop().await;
}

/// Uploads sent at once: every one is stored and processed, none lost, all alike.
const CONCURRENT_UPLOADS: usize = 20;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn uploads_at_once_all_finish() {
    let server = std::sync::Arc::new(Server::start().await);
    let key = server.key("alice");
    let walk = short_walk();
    let uploads = (0..CONCURRENT_UPLOADS).map(|_| {
        let (server, key, walk) = (server.clone(), key.clone(), walk.clone());
        tokio::spawn(async move {
            let resp = server.upload(&key, "", walk).await;
            assert_eq!(resp.status(), StatusCode::ACCEPTED);
            let v: Value = resp.json().await.expect("JSON");
            v["id"].as_str().expect("id").to_string()
        })
    });
    let mut ids = Vec::new();
    for u in uploads {
        ids.push(u.await.expect("upload task"));
    }
    let mut metrics = Vec::new();
    for id in &ids {
        let s = server.wait(&key, id).await;
        assert_eq!(s["status"], "done", "{s}");
        metrics.push(s["metrics"].clone());
    }
    assert!(metrics.windows(2).all(|w| w[0] == w[1]));
    let list = server
        .get_json("/v1/sessions?limit=200", &key, StatusCode::OK)
        .await;
    assert_eq!(
        list["sessions"].as_array().unwrap().len(),
        CONCURRENT_UPLOADS
    );
    match std::sync::Arc::try_unwrap(server) {
        Ok(server) => {
            server.stop().await;
        }
        Err(_) => panic!("the server is still shared"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn raw_gives_the_upload_back_and_delete_removes_everything() {
    let server = Server::start().await;
    let alice = server.key("alice");
    let bob = server.key("bob");
    let (id, _) = upload_done(&server, &alice).await;
    let raw = server
        .get(&format!("/v1/sessions/{id}/raw"), Some(&alice))
        .await
        .expect("request");
    assert_eq!(raw.status(), StatusCode::OK);
    assert_eq!(
        raw.bytes().await.expect("body").as_ref(),
        short_walk().as_slice(),
        "the upload back byte for byte"
    );
    // Another owner cannot delete it: 404 as for a missing session, and it stays.
    let path = format!("/v1/sessions/{id}");
    problem(
        server.delete(&path, &bob).await.expect("request"),
        StatusCode::NOT_FOUND,
    )
    .await;
    server.get_json(&path, &alice, StatusCode::OK).await;

    let resp = server.delete(&path, &alice).await.expect("request");
    assert_eq!(resp.status(), StatusCode::NO_CONTENT);
    for gone in [
        path.clone(),
        format!("{path}/raw"),
        format!("{path}/trajectory"),
        format!("{path}/trajectory.geojson"),
    ] {
        problem(
            server.get(&gone, Some(&alice)).await.expect("request"),
            StatusCode::NOT_FOUND,
        )
        .await;
    }
    let list = server
        .get_json("/v1/sessions", &alice, StatusCode::OK)
        .await;
    assert_eq!(list["sessions"], Value::Array(vec![]));
    problem(
        server.delete(&path, &alice).await.expect("request"),
        StatusCode::NOT_FOUND,
    )
    .await;
    server.stop().await;
}
