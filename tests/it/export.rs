//! The GPX, KML and CSV exports, read back by the georust `gpx` and `kml` readers (and an
//! the csv crate for the CSV), against `GET /trajectory` and the GeoJSON's footfalls.

use crate::common::{Server, accepted, problem, short_walk};
use kml::Kml;
use kml::types::Geometry;
use reqwest::StatusCode;
use serde_json::Value;

/// A name a spreadsheet would run as a formula, with a comma and quotes to be quoted.
const FORMULA_NAME: &str = "=HYPERLINK(\"http://x\",\"office\")";
const EVERY: usize = 50;

struct Walk {
    server: Server,
    key: String,
    id: String,
    /// `GET /trajectory?every=EVERY`'s points.
    points: Vec<Value>,
    /// The footfalls of the GeoJSON: [lon, lat, height].
    footfalls: Vec<Value>,
    created_ms: i64,
}

async fn walk(query: &str) -> Walk {
    let server = Server::start().await;
    let key = server.key("alice");
    let (id, _) = accepted(server.upload(&key, query, short_walk()).await).await;
    let s = server.wait(&key, &id).await;
    assert_eq!(s["status"], "done", "{s}");
    assert_eq!(s["start"]["given"], query.contains("longitude_deg"), "{s}");
    let created_ms = pednav::store::parse_rfc3339(s["created_at"].as_str().unwrap()).unwrap();
    let t = server
        .get_json(
            &format!("/v1/sessions/{id}/trajectory?every={EVERY}"),
            &key,
            StatusCode::OK,
        )
        .await;
    let points = t["points"].as_array().unwrap().clone();
    assert!(points.len() > 100, "{} points", points.len());
    let mut footfalls = Vec::new();
    if query.contains("longitude_deg") {
        let g = server
            .get_json(
                &format!("/v1/sessions/{id}/trajectory.geojson"),
                &key,
                StatusCode::OK,
            )
            .await;
        footfalls = g["features"].as_array().unwrap()[1..]
            .iter()
            .map(|f| f["geometry"]["coordinates"].clone())
            .collect();
        assert!(footfalls.len() > 5, "{} footfalls", footfalls.len());
    }
    Walk {
        server,
        key,
        id,
        points,
        footfalls,
        created_ms,
    }
}

async fn body(w: &Walk, path: &str, accept: Option<&str>) -> (String, String) {
    let mut req = w.server.client.get(w.server.url(path)).bearer_auth(&w.key);
    if let Some(a) = accept {
        req = req.header("accept", a);
    }
    let resp = req.send().await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK, "GET {path}");
    let ct = resp.headers()["content-type"].to_str().unwrap().to_string();
    (ct, resp.text().await.unwrap())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gpx_has_every_point_and_footfall_of_the_trajectory() {
    let w = walk("latitude_deg=51.5&longitude_deg=-0.12&height_m=30").await;
    let path = format!("/v1/sessions/{}/trajectory.gpx?every={EVERY}", w.id);
    let (ct, text) = body(&w, &path, None).await;
    assert_eq!(ct, "application/gpx+xml");
    let doc = gpx::read(text.as_bytes()).expect("GPX the gpx crate reads");
    assert_eq!(doc.version, gpx::GpxVersion::Gpx11);
    assert_eq!(doc.tracks.len(), 1);
    assert_eq!(doc.tracks[0].segments.len(), 1);
    let pts = &doc.tracks[0].segments[0].points;
    assert_eq!(pts.len(), w.points.len());
    for (got, want) in [
        (&pts[0], &w.points[0]),
        (pts.last().unwrap(), w.points.last().unwrap()),
    ] {
        // The same digits as the JSON's, so the same f64.
        assert_eq!(got.point().y(), f(&want["lat"]));
        assert_eq!(got.point().x(), f(&want["lon"]));
        assert_eq!(got.elevation, Some(f(&want["height"])));
        let time = got.time.unwrap().format().unwrap();
        let ms = pednav::store::parse_rfc3339(&time).unwrap();
        assert_eq!(
            ms,
            w.created_ms + (f(&want["t"]) * 1e3).round() as i64,
            "{time}"
        );
    }
    assert_eq!(doc.waypoints.len(), w.footfalls.len());
    for (wpt, ff) in doc.waypoints.iter().zip(&w.footfalls) {
        assert_eq!(wpt.point().x(), f(&ff[0]));
        assert_eq!(wpt.point().y(), f(&ff[1]));
    }
    // By Accept on /trajectory, the same document.
    let by_accept = format!("/v1/sessions/{}/trajectory?every={EVERY}", w.id);
    let (ct2, text2) = body(&w, &by_accept, Some("application/gpx+xml")).await;
    assert_eq!((ct2.as_str(), &text2), (ct.as_str(), &text));
}

fn placemarks(k: &Kml, out: &mut Vec<kml::types::Placemark>) {
    match k {
        Kml::KmlDocument(d) => d.elements.iter().for_each(|e| placemarks(e, out)),
        Kml::Document { elements, .. } => elements.iter().for_each(|e| placemarks(e, out)),
        Kml::Folder(fo) => fo.elements.iter().for_each(|e| placemarks(e, out)),
        Kml::Placemark(p) => out.push(p.clone()),
        _ => {}
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kml_has_one_linestring_and_a_placemark_per_footfall() {
    let w = walk("latitude_deg=51.5&longitude_deg=-0.12").await;
    let path = format!("/v1/sessions/{}/trajectory.kml?every={EVERY}", w.id);
    let (ct, text) = body(&w, &path, None).await;
    assert_eq!(ct, "application/vnd.google-earth.kml+xml");
    let doc: Kml = text.parse().expect("KML the kml crate reads");
    let mut marks = Vec::new();
    placemarks(&doc, &mut marks);
    let lines: Vec<_> = marks
        .iter()
        .filter_map(|p| match &p.geometry {
            Some(Geometry::LineString(l)) => Some(l),
            _ => None,
        })
        .collect();
    assert_eq!(lines.len(), 1);
    let coords = &lines[0].coords;
    assert_eq!(coords.len(), w.points.len());
    for (got, want) in [
        (&coords[0], &w.points[0]),
        (coords.last().unwrap(), w.points.last().unwrap()),
    ] {
        assert_eq!(
            (got.x, got.y, got.z),
            (f(&want["lon"]), f(&want["lat"]), Some(f(&want["height"])))
        );
    }
    let points: Vec<_> = marks
        .iter()
        .filter_map(|p| match &p.geometry {
            Some(Geometry::Point(pt)) => Some(pt.coord),
            _ => None,
        })
        .collect();
    assert_eq!(points.len(), w.footfalls.len());
    for (got, ff) in points.iter().zip(&w.footfalls) {
        assert_eq!((got.x, got.y), (f(&ff[0]), f(&ff[1])));
    }
    let by_accept = format!("/v1/sessions/{}/trajectory?every={EVERY}", w.id);
    let (_, text2) = body(&w, &by_accept, Some("application/vnd.google-earth.kml+xml")).await;
    assert_eq!(text2, text);
}

/// Every record, the header included, as the csv crate reads RFC 4180 (quoted fields with
/// commas and doubled quotes), each record required to have the header's nine fields.
fn read_csv(text: &str) -> Vec<Vec<String>> {
    assert!(text.ends_with("\r\n"), "the CSV ends with CRLF");
    csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(text.as_bytes())
        .records()
        .map(|r| {
            let r = r.expect("a CSV record the csv crate reads");
            assert_eq!(r.len(), 9, "{r:?}");
            r.iter().map(str::to_string).collect()
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn csv_is_local_metres_and_guards_formulas() {
    // No start point: the CSV needs none, GPX and KML say what to give.
    let name: String = url_encode(FORMULA_NAME);
    let w = walk(&format!("name={name}&device=%2Bdev")).await;
    let path = format!("/v1/sessions/{}/trajectory.csv?every={EVERY}", w.id);
    let (ct, text) = body(&w, &path, None).await;
    assert_eq!(ct, "text/csv; charset=utf-8");
    let rows = read_csv(&text);
    assert_eq!(
        rows[0],
        [
            "session", "name", "device", "kind", "index", "t", "north", "east", "down"
        ]
    );
    let path_rows: Vec<_> = rows[1..].iter().filter(|r| r[3] == "path").collect();
    let foot_rows: Vec<_> = rows[1..].iter().filter(|r| r[3] == "footfall").collect();
    assert_eq!(path_rows.len(), w.points.len());
    assert_eq!(path_rows.len() + foot_rows.len(), rows.len() - 1);
    assert!(foot_rows.len() > 5);
    for r in &rows[1..] {
        assert_eq!(r[0], w.id);
        assert_eq!(
            r[1],
            format!("'{FORMULA_NAME}"),
            "a formula is kept as text"
        );
        assert_eq!(r[2], "'+dev");
    }
    for (got, want) in [
        (path_rows[0], &w.points[0]),
        (*path_rows.last().unwrap(), w.points.last().unwrap()),
    ] {
        for (col, name) in [(5, "t"), (6, "north"), (7, "east"), (8, "down")] {
            assert_eq!(got[col].parse::<f64>().unwrap(), f(&want[name]), "{name}");
        }
    }
    let by_accept = format!("/v1/sessions/{}/trajectory?every={EVERY}", w.id);
    let (_, text2) = body(&w, &by_accept, Some("text/csv")).await;
    assert_eq!(text2, text);

    for ext in ["gpx", "kml"] {
        let resp = w
            .server
            .get(
                &format!("/v1/sessions/{}/trajectory.{ext}", w.id),
                Some(&w.key),
            )
            .await
            .unwrap();
        let p = problem(resp, StatusCode::CONFLICT).await;
        let detail = p["detail"].as_str().unwrap();
        assert!(
            detail.contains("latitude_deg") && detail.contains("longitude_deg"),
            "{detail}"
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn exports_are_the_owners_and_check_every() {
    let w = walk("latitude_deg=51.5&longitude_deg=-0.12").await;
    let other = w.server.key("mallory");
    for ext in ["gpx", "kml", "csv"] {
        let path = format!("/v1/sessions/{}/trajectory.{ext}", w.id);
        let resp = w.server.get(&path, Some(&other)).await.unwrap();
        problem(resp, StatusCode::NOT_FOUND).await;
        let resp = w.server.get(&path, None).await.unwrap();
        problem(resp, StatusCode::UNAUTHORIZED).await;
        let resp = w
            .server
            .get(&format!("{path}?every=0"), Some(&w.key))
            .await
            .unwrap();
        let p = problem(resp, StatusCode::BAD_REQUEST).await;
        assert!(p["detail"].as_str().unwrap().contains("every"), "{p}");
    }
}

fn url_encode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}
