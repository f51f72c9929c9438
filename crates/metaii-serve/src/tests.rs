//! The API in process: every endpoint, the refusals, the cancellation of superseded requests.

use super::*;
use tower::ServiceExt;

fn app() -> Arc<App> {
    App::new(&Options { cache_bytes: 256 << 20, ..Options::default() }).unwrap()
}

async fn call(app: &Arc<App>, req: Request) -> (StatusCode, String, Vec<u8>) {
    let r = router(app.clone()).oneshot(req).await.unwrap();
    let kind = r.headers().get(header::CONTENT_TYPE).map(|v| v.to_str().unwrap().to_string()).unwrap_or_default();
    let status = r.status();
    (status, kind, body_bytes(r).await)
}

fn error_of(body: &[u8]) -> String {
    let v: serde_json::Value = serde_json::from_slice(body).unwrap();
    v["error"].as_str().unwrap().to_string()
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap()
}

#[test]
fn every_endpoint_answers() {
    rt().block_on(async {
        let app = app();
        let (s, kind, body) = call(&app, get_request("/")).await;
        assert_eq!((s, kind.as_str()), (StatusCode::OK, "text/html; charset=utf-8"));
        assert!(String::from_utf8(body).unwrap().contains("<script src=\"/app.js\">"));
        let (s, _, body) = call(&app, get_request("/app.js")).await;
        assert!(s == StatusCode::OK && body.starts_with(b"// metaii serve's page"));
        let (s, _, body) = call(&app, get_request("/api/openapi.json")).await;
        let spec: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(s, StatusCode::OK);
        for p in ["/api/system", "/api/render", "/api/view", "/api/focus-cue", "/api/stats", "/api/openapi.json"] {
            assert!(spec["paths"][p].is_object(), "{p} is described");
        }
        let (s, _, body) = call(&app, get_request("/api/system")).await;
        let sys: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(s, StatusCode::OK);
        assert_eq!(sys["layers"][0]["name"], "three");
        assert!((sys["system"]["cdp_z_m"].as_f64().unwrap() + 36.25e-3).abs() < 1e-6);
        let (s, kind, body) = call(&app, get_request("/api/render?colour=green")).await;
        assert_eq!((s, kind.as_str()), (StatusCode::OK, "image/png"));
        assert!(body.starts_with(b"\x89PNG"));
        let (s, kind, body) = call(&app, get_request("/api/view?retina=64&focus_mm=-46.25")).await;
        assert_eq!((s, kind.as_str()), (StatusCode::OK, "image/png"));
        assert!(body.starts_with(b"\x89PNG"));
        let (s, _, body) = call(&app, get_request("/api/view?retina=64&focus_mm=-46.25&format=json")).await;
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(s, StatusCode::OK);
        assert_eq!(v["eye_cached"], false, "the PNG request's view, answered from the cache as it was made");
        let (_, _, body) = call(&app, get_request("/api/view?retina=64&focus_mm=-46.25&format=json&solo=d")).await;
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(v["eye_cached"], true, "another image through the same eye uses the prepared eye");
        assert_eq!(v["diagnostics"].as_array().unwrap().len(), 3);
        let (s, _, body) = call(&app, get_request("/api/focus-cue?retina=64&focus_mm=-46.25&colour=green")).await;
        let f: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(s, StatusCode::OK);
        assert_eq!(f["sharper"], "d");
        let (s, _, body) = call(&app, get_request("/api/stats")).await;
        let st: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(s, StatusCode::OK);
        assert!(st["cache"]["bytes"].as_u64().unwrap() <= 256 << 20 && st["cache"]["entries"].as_u64().unwrap() > 0);
        // POST takes the same keys as a JSON object.
        let post = Request::builder()
            .method(Method::POST)
            .uri("/api/view")
            .body(Body::from(r#"{"retina": 64, "focus_mm": -46.25, "format": "json"}"#))
            .unwrap();
        let (s, _, body) = call(&app, post).await;
        assert_eq!(s, StatusCode::OK);
        assert_eq!(serde_json::from_slice::<serde_json::Value>(&body).unwrap()["retina"]["samples"], 64);
    });
}

#[test]
fn bad_requests_are_refused_with_one_line_and_the_server_stays_up() {
    rt().block_on(async {
        let app = app();
        for (uri, status, says) in [
            ("/api/view?focus_mm=abc", StatusCode::BAD_REQUEST, "focus_mm: expected a number of millimetres, got `abc`"),
            ("/api/view?focus_mm=30&retina=32", StatusCode::BAD_REQUEST, "focus_mm/angle_deg/pupil_mm:"),
            ("/api/view?colour=purple", StatusCode::BAD_REQUEST, "colour: expected red, green, blue or white"),
            ("/api/view?format=gif", StatusCode::BAD_REQUEST, "format: expected png or json"),
            ("/api/render?format=json", StatusCode::BAD_REQUEST, "format: only /api/view takes a format"),
            ("/api/system?pupil_mm=-2", StatusCode::BAD_REQUEST, "pupil_mm:"),
            ("/api/system?depth_mm=-30", StatusCode::BAD_REQUEST, "depth_mm: expected 2 depths"),
            ("/api/system?system=nope", StatusCode::BAD_REQUEST, "system: `nope` is not a built-in system"),
            ("/api/system?wat=1", StatusCode::BAD_REQUEST, "wat: unknown parameter"),
            ("/api/view?seq=x", StatusCode::BAD_REQUEST, "seq: expected a whole number"),
            ("/api/view?retina=1024&method=reference&rays=2000", StatusCode::BAD_REQUEST, "would take about"),
            ("/api/nothing", StatusCode::NOT_FOUND, "/api/nothing: no such page or endpoint"),
            // Scenes: only built-in names without a --scene folder; traversal refused before any file is touched.
            ("/api/system?scene=../../etc/passwd", StatusCode::BAD_REQUEST, "no --scene folder"),
            ("/api/system?scene=%2Fetc%2Fpasswd", StatusCode::BAD_REQUEST, "no --scene folder"),
        ] {
            let (s, kind, body) = call(&app, get_request(uri)).await;
            assert_eq!((s, kind.as_str()), (status, "application/json"), "{uri}");
            let e = error_of(&body);
            assert!(e.contains(says) && !e.contains('\n'), "{uri}: {e}");
        }
        let big = format!(r#"{{"scene": "{}"}}"#, "x".repeat(100_000));
        let post = Request::builder().method(Method::POST).uri("/api/system").body(Body::from(big)).unwrap();
        let (s, _, body) = call(&app, post).await;
        assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE);
        assert_eq!(error_of(&body), "body: larger than the limit of 65536 bytes");
        let put = Request::builder().method(Method::PUT).uri("/api/view").body(Body::empty()).unwrap();
        let (s, _, body) = call(&app, put).await;
        assert!(s == StatusCode::METHOD_NOT_ALLOWED && error_of(&body).starts_with("PUT /api/view: not allowed"), "{s}");
        let post = Request::builder().method(Method::POST).uri("/api/system").body(Body::from("[1, 2]")).unwrap();
        let (s, _, body) = call(&app, post).await;
        assert!(s == StatusCode::BAD_REQUEST && error_of(&body).starts_with("body: expected a JSON object"));
        // Still answering.
        let (s, _, _) = call(&app, get_request("/api/system")).await;
        assert_eq!(s, StatusCode::OK);
        let st: serde_json::Value = serde_json::from_slice(&call(&app, get_request("/api/stats")).await.2).unwrap();
        assert_eq!(st["errors"].as_u64().unwrap(), 17, "{st}");
    });
}

#[test]
fn scene_paths_outside_the_folder_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("scenes");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(dir.path().join("secret.toml"), "x = 1\n").unwrap();
    #[cfg(unix)]
    std::os::unix::fs::symlink(dir.path().join("secret.toml"), root.join("link.toml")).unwrap();
    let app = App::new(&Options { scenes: Some(root), ..Options::default() }).unwrap();
    rt().block_on(async {
        for (q, says) in [
            ("scene=..%2Fsecret.toml", "scene: expected a relative path inside the scene folder, without `..`"),
            ("scene=%2Fetc%2Fpasswd", "scene: expected a relative path inside the scene folder"),
            ("scene=a%2F..%2F..%2Fsecret.toml", "without `..`"),
            ("scene=missing.toml", "scene missing.toml:"),
            #[cfg(unix)]
            ("scene=link.toml", "scene link.toml: resolves outside the scene folder"),
        ] {
            let (s, _, body) = call(&app, get_request(&format!("/api/system?{q}"))).await;
            assert_eq!(s, StatusCode::BAD_REQUEST, "{q}");
            assert!(error_of(&body).contains(says), "{q}: {}", error_of(&body));
        }
    });
}

/// A client's request that is still waiting when the same client sends a newer one is answered 409 without
/// being computed; the newest is answered.
#[test]
fn superseded_requests_are_dropped_unstarted() {
    let app = App::new(&Options { workers: 1, cache_bytes: 256 << 20, ..Options::default() }).unwrap();
    rt().block_on(async {
        // Hold the only permit, so that every request below waits.
        let permit = app.permits.clone().acquire_owned().await.unwrap();
        let mut tasks = Vec::new();
        for seq in 1..=4 {
            let app = app.clone();
            let uri = format!("/api/view?retina=48&angle_deg={}&client=c1&seq={seq}", seq as f64 * 0.5);
            tasks.push(tokio::spawn(async move { call(&app, get_request(&uri)).await.0 }));
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let before = app.explorer.stats().misses;
        drop(permit);
        let mut status = Vec::new();
        for t in tasks {
            status.push(t.await.unwrap());
        }
        assert_eq!(status, vec![StatusCode::CONFLICT, StatusCode::CONFLICT, StatusCode::CONFLICT, StatusCode::OK]);
        // Only the newest state was computed (its view, eye, kernel-free table... but no older view).
        let views = app.explorer.stats().misses - before;
        assert!(views > 0);
        let (s, _, _) = call(&app, get_request("/api/view?retina=48&angle_deg=0.5&client=c2&seq=1")).await;
        assert_eq!(s, StatusCode::OK, "another client is not superseded by c1");
    });
}

/// A panic in a computation is a 500 with its message, and the server answers the next request; a request
/// over the time limit is a 503.
#[test]
fn internal_errors_and_timeouts_leave_the_server_up() {
    rt().block_on(async {
        let app = app();
        let r = answer(app.clone(), get_request("/api/x"), Endpoint::Panic).await;
        assert_eq!(r.status(), StatusCode::INTERNAL_SERVER_ERROR);
        assert_eq!(error_of(&body_bytes(r).await), "internal error: a deliberate panic");
        let (s, _, _) = call(&app, get_request("/api/view?retina=32")).await;
        assert_eq!(s, StatusCode::OK, "still answering");
        let slow = App::new(&Options { timeout: Duration::from_millis(1), ..Options::default() }).unwrap();
        let (s, _, body) = call(&slow, get_request("/api/focus-cue?retina=128")).await;
        assert_eq!(s, StatusCode::SERVICE_UNAVAILABLE);
        assert!(error_of(&body).starts_with("request: took longer than the server's limit of 0.001 s"), "{}", error_of(&body));
    });
}

/// The OpenAPI description names every query key the explorer reads, and every path the router serves.
#[test]
fn the_openapi_description_covers_the_api() {
    let spec: serde_json::Value = serde_json::from_str(OPENAPI_JSON).unwrap();
    let params = spec["components"]["parameters"].as_object().unwrap();
    for k in metaii_api::live::KEYS {
        assert!(params.contains_key(*k), "{k} is described");
    }
    for (path, methods) in [("/api/system", 2), ("/api/render", 2), ("/api/view", 2), ("/api/focus-cue", 2), ("/api/stats", 1)] {
        assert_eq!(spec["paths"][path].as_object().map(|m| m.len()), Some(methods), "{path}");
    }
}
