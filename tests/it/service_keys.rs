//! `pednav keys create|list|revoke`, and what the server makes of the keys.

use crate::common;

use common::{BIN, Server, keys_create, problem};
use reqwest::StatusCode;
use std::process::{Command, Output};

fn keys(db: &std::path::Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .arg("keys")
        .args(args)
        .arg("--db")
        .arg(db)
        .output()
        .expect("run pednav keys")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn create_list_revoke() {
    let server = Server::start().await;
    let key = keys_create(&server.db, "alice");
    // 256 random bits as hex after the prefix; never stored as such.
    assert_eq!(key.len(), "pednav_".len() + 64, "{key}");
    assert!(key.starts_with("pednav_"));
    assert_ne!(key, keys_create(&server.db, "bob"));
    assert_eq!(
        server
            .get("/v1/sessions", Some(&key))
            .await
            .expect("request")
            .status(),
        StatusCode::OK
    );
    let db_bytes = std::fs::read(&server.db).expect("database file");
    let wal = std::fs::read(server.db.with_extension("db-wal")).unwrap_or_default();
    for bytes in [db_bytes, wal] {
        assert!(
            !bytes.windows(key.len()).any(|w| w == key.as_bytes()),
            "the key itself is in the database"
        );
    }

    let out = keys(&server.db, &["list"]);
    assert!(out.status.success());
    let list = String::from_utf8(out.stdout).expect("UTF-8");
    assert!(
        list.lines()
            .any(|l| l.starts_with("1\talice\t") && l.ends_with("active")),
        "{list}"
    );
    assert!(!list.contains(&key), "list shows the key: {list}");

    let out = keys(&server.db, &["revoke", "1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let p = problem(
        server
            .get("/v1/sessions", Some(&key))
            .await
            .expect("request"),
        StatusCode::UNAUTHORIZED,
    )
    .await;
    assert!(p["detail"].as_str().unwrap().contains("revoked"), "{p}");
    let list = String::from_utf8(keys(&server.db, &["list"]).stdout).expect("UTF-8");
    assert!(
        list.lines()
            .any(|l| l.starts_with("1\talice\t") && l.contains("revoked 20")),
        "{list}"
    );

    // Revoking again, or a key that does not exist: exit status 2 with a message.
    for id in ["1", "99"] {
        let out = keys(&server.db, &["revoke", id]);
        assert_eq!(out.status.code(), Some(2), "revoke {id}");
        assert!(!out.stderr.is_empty());
    }
    server.stop().await;
}

/// Listing or revoking keys in a database that is not there fails (status 2, the path
/// named) and makes no database, where `create` makes one.
#[test]
fn list_and_revoke_do_not_create_a_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("typo.db");
    for args in [&["list"][..], &["revoke", "1"]] {
        let out = keys(&db, args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("typo.db") && err.contains("no database"),
            "{err}"
        );
        assert!(!db.exists(), "{args:?} made {}", db.display());
    }
    keys_create(&db, "alice");
    assert!(keys(&db, &["list"]).status.success());
}
