//! The web page end to end in a real headless Chromium driven over WebDriver: the real
//! server on a random port with a temporary SQLite file; a spatial task submitted through
//! the form; the plan page showing every step and its explanation; the step slider moving
//! the agent on the map; the precedent the plan left; a PDDL task with an error shown at its
//! line; a task named with HTML shown as text. Screenshots go to `target/web-e2e/`.
//!
//! It needs Chromium and its driver (Debian: `chromium`, `chromium-driver`; or the paths in
//! `HIERMAP_CHROMIUM` and `HIERMAP_CHROMEDRIVER`), so plain `cargo test` lists it as ignored;
//! `.ci/run` installs both and runs it with `cargo test --test web_e2e -- --ignored`, where
//! a missing browser fails it.

#[path = "it/common/mod.rs"]
mod common;

use common::fixture;
use common::server::{Api, Server, temp_db};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const WAIT: Duration = Duration::from_secs(30);
/// WebDriver's key code of the right arrow.
const ARROW_RIGHT: &str = "\u{E014}";
const HOME: &str = "\u{E011}";

fn tool(env: &str, default: &str) -> PathBuf {
    let p = PathBuf::from(std::env::var(env).unwrap_or_else(|_| default.to_string()));
    assert!(
        p.exists(),
        "{} is not there: install Debian's chromium and chromium-driver (as .ci/run does) or set {env}",
        p.display()
    );
    p
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// chromedriver on a port of its own, stopped when dropped.
struct Driver {
    child: Child,
    url: String,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_driver() -> Driver {
    let port = free_port();
    let child = Command::new(tool("HIERMAP_CHROMEDRIVER", "/usr/bin/chromedriver"))
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("chromedriver starts");
    Driver {
        child,
        url: format!("http://127.0.0.1:{port}"),
    }
}

async fn browser(driver: &Driver) -> Client {
    let chromium = tool("HIERMAP_CHROMIUM", "/usr/bin/chromium");
    let caps = json!({
        "browserName": "chrome",
        "goog:chromeOptions": {
            "binary": chromium,
            "args": ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                     "--window-size=1280,1000"],
        }
    });
    let caps: serde_json::Map<String, Value> = caps.as_object().unwrap().clone();
    let started = Instant::now();
    loop {
        let connector = hyper_util::client::legacy::connect::HttpConnector::new();
        match ClientBuilder::new(connector)
            .capabilities(caps.clone())
            .connect(&driver.url)
            .await
        {
            Ok(c) => return c,
            Err(e) if started.elapsed() < WAIT => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("no WebDriver session at {}: {e}", driver.url),
        }
    }
}

fn shots() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .parent()
        .expect("the target folder")
        .join("web-e2e");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

async fn shot(c: &Client, name: &str) {
    let png = c.screenshot().await.expect("a screenshot");
    std::fs::write(shots().join(format!("{name}.png")), png).unwrap();
}

async fn text_of(c: &Client, css: &str) -> String {
    c.find(Locator::Css(css)).await.unwrap().text().await.unwrap()
}

async fn wait_for(c: &Client, css: &str) -> fantoccini::elements::Element {
    c.wait()
        .at_most(WAIT)
        .for_element(Locator::Css(css))
        .await
        .unwrap_or_else(|e| panic!("no {css} within {WAIT:?}: {e}"))
}

/// Polls `cond` (a script returning a boolean) until it holds.
async fn wait_until(c: &Client, what: &str, script: &str) {
    let started = Instant::now();
    loop {
        if c.execute(script, vec![]).await.unwrap() == json!(true) {
            return;
        }
        assert!(started.elapsed() < WAIT, "{what}: not within {WAIT:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Runs `script` in the page and gives what it returns.
async fn run_js(c: &Client, script: &str) -> serde_json::Value {
    c.execute(script, vec![]).await.unwrap()
}

/// Moves the page's step slider to step `n`, as a user dragging it would.
async fn slide_to(c: &Client, n: impl std::fmt::Display) {
    let script = format!(
        "const s = document.getElementById('step-slider'); s.value = '{n}'; s.dispatchEvent(new Event('input'));"
    );
    run_js(c, &script).await;
}

async fn agent_at(c: &Client) -> (f64, f64) {
    let v = run_js(
        c,
        "const a = document.getElementById('agent'); return [Number(a.dataset.x), Number(a.dataset.y)];",
    )
    .await;
    (v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
}

#[test]
#[ignore = "needs Chromium and chromedriver: .ci/run runs it (cargo test --test web_e2e -- --ignored)"]
fn the_web_page_in_a_real_browser() {
    let (_dir, db) = temp_db();
    let server = Server::start(&db, &[]);
    let base = format!("http://{}", server.addr);
    let driver = start_driver();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let c = browser(&driver).await;

        // A spatial task through the form (the example the form offers).
        c.goto(&format!("{base}/submit")).await.unwrap();
        wait_for(&c, "#submit-form").await;
        c.find(Locator::Css("#example")).await.unwrap().select_by_value("spatial").await.unwrap();
        wait_until(&c, "the example fills the form", "return document.getElementById('problem').value.length > 0").await;
        shot(&c, "01-submit").await;
        c.find(Locator::Css("#submit-form button[type=submit]")).await.unwrap().click().await.unwrap();
        wait_until(&c, "the plan page", "return /^\\/plans\\/\\d+$/.test(location.pathname)").await;
        wait_for(&c, "#story").await;
        let url = c.current_url().await.unwrap();
        let id: i64 = url.path().rsplit('/').next().unwrap().parse().unwrap();

        // Every step and its explanation, as the API has them.
        let plan = server.get(&format!("/api/plans/{id}")).json();
        assert_eq!(plan["status"], "solved", "{plan}");
        let steps = plan["steps"].as_array().unwrap();
        assert!(!steps.is_empty());
        let shown = c.find_all(Locator::Css("#story .step")).await.unwrap();
        assert_eq!(shown.len(), steps.len(), "one item per step");
        for (el, st) in shown.iter().zip(steps) {
            let why = el.find(Locator::Css(".why")).await.unwrap().text().await.unwrap();
            assert_eq!(why, st["explanation"].as_str().unwrap());
            let act = el.find(Locator::Css(".act")).await.unwrap().text().await.unwrap();
            assert!(act.starts_with(st["action"].as_str().unwrap()), "{act}");
        }
        wait_for(&c, "#map-svg").await;
        shot(&c, "02-plan").await;

        // The slider moves the agent to where each step leaves it.
        let start = agent_at(&c).await;
        let slider = c.find(Locator::Css("#step-slider")).await.unwrap();
        let mut moved = None;
        for k in 1..=steps.len() {
            slider.send_keys(ARROW_RIGHT).await.unwrap();
            let at = agent_at(&c).await;
            let st = &steps[k - 1]["state"];
            assert_eq!(at, (st["x"].as_f64().unwrap(), st["y"].as_f64().unwrap()), "after step {k}");
            if at != start && moved.is_none() {
                moved = Some(k);
            }
        }
        assert!(moved.is_some(), "the agent moved at some step");
        let current = text_of(&c, "#story .step.current .n").await;
        assert_eq!(current, format!("{}.", steps.len()), "the last step is marked current");
        shot(&c, "03-slider").await;
        // Half way, the map in view: the picture of the README.
        slider.send_keys(HOME).await.unwrap();
        assert_eq!(agent_at(&c).await, start, "Home goes back to the start");
        for _ in 0..steps.len() / 2 {
            slider.send_keys(ARROW_RIGHT).await.unwrap();
        }
        run_js(&c, "document.querySelector('h2').scrollIntoView()").await;
        shot(&c, "07-plan-half-way").await;
        let nulls = run_js(&c, "return document.getElementById('main').innerText.includes('null')").await;
        assert_eq!(nulls, json!(false), "no stray null on the page");

        // The precedent the plan left.
        let link = wait_for(&c, "ul.made a").await;
        let precedent = link.text().await.unwrap();
        link.click().await.unwrap();
        wait_until(&c, "the precedent page", "return location.pathname.startsWith('/precedents/')").await;
        wait_for(&c, "h1").await;
        assert_eq!(text_of(&c, "h1").await, format!("Precedent {precedent}"));
        shot(&c, "04-precedent").await;

        // A PDDL task with an error: the message names its line.
        c.goto(&format!("{base}/submit")).await.unwrap();
        wait_for(&c, "#submit-form").await;
        let domain = fixture("http/blocks-domain.pddl");
        c.find(Locator::Css("#domain")).await.unwrap().send_keys(&domain).await.unwrap();
        let problem = "(define (problem bad) (:domain blocks)\n  (:objects a b - block)\n  (:init (handempty) (clearr a))\n  (:goal (on a b)))\n";
        c.find(Locator::Css("#problem")).await.unwrap().send_keys(problem).await.unwrap();
        c.find(Locator::Css("#submit-form button[type=submit]")).await.unwrap().click().await.unwrap();
        let error = wait_for(&c, "#task-error").await.text().await.unwrap();
        assert!(error.contains("problem line 3"), "{error}");
        shot(&c, "05-error").await;

        // A task named with HTML shows as text, in the list and on its page.
        let name = r#"<img src=x onerror="window.__xss=1"><script>window.__xss=2</script>"#;
        let r = server.post_json(
            "/api/tasks",
            &json!({ "domain": domain, "problem": fixture("http/tower-4.pddl"), "name": name }),
        );
        assert_eq!(r.status, 201, "{}", r.text());
        let xss_id = r.json()["id"].as_i64().unwrap();
        c.goto(&format!("{base}/")).await.unwrap();
        wait_for(&c, "table").await;
        let listed = text_of(&c, &format!("tr[data-id='{xss_id}']")).await;
        assert!(listed.contains(name), "{listed}");
        shot(&c, "06-list").await;
        c.goto(&format!("{base}/plans/{xss_id}")).await.unwrap();
        wait_for(&c, "#story").await;
        assert_eq!(text_of(&c, "h1").await, name);
        let ran = run_js(&c, "return window.__xss === undefined").await;
        assert_eq!(ran, json!(true), "no script of the name ran");

        // A coalition's plan: a colour per agent on its steps, the message, the auction.
        let r = server.post_json(
            "/api/tasks",
            &json!({ "domain": fixture("blocks-ma/domain.pddl"), "problem": fixture("blocks-ma/p03-three.pddl") }),
        );
        assert_eq!(r.status, 201, "{}", r.text());
        let ma = r.json();
        let ma_id = ma["id"].as_i64().unwrap();
        c.goto(&format!("{base}/plans/{ma_id}")).await.unwrap();
        wait_for(&c, "#message").await;
        let said = ma["steps"].as_array().unwrap().last().unwrap().clone();
        assert_eq!(said["kind"], "communicate");
        let message = text_of(&c, "#message").await;
        assert!(message.contains(said["explanation"].as_str().unwrap()), "{message}");
        let agents: Vec<String> = ma["coalition"]["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap().to_string())
            .collect();
        let shown = c.find_all(Locator::Css("#story .step")).await.unwrap();
        assert_eq!(shown.len(), ma["steps"].as_array().unwrap().len());
        for (el, st) in shown.iter().zip(ma["steps"].as_array().unwrap()) {
            let k = agents.iter().position(|a| st["agent"] == *a).expect("a coalition agent");
            let class = el.attr("class").await.unwrap().unwrap_or_default();
            assert!(class.split(' ').any(|c| c == format!("agent-{k}")), "{class} for {st}");
        }
        // Different agents, different colours (computed, not just classes).
        let colours = run_js(&c, "return [...new Set([...document.querySelectorAll('#story .step')].map(e => getComputedStyle(e).borderLeftColor))].length").await;
        let acting: std::collections::BTreeSet<&str> =
            ma["steps"].as_array().unwrap().iter().map(|s| s["agent"].as_str().unwrap()).collect();
        assert_eq!(colours, json!(acting.len()), "a colour per agent");
        let rows = c.find_all(Locator::Css("#candidates tbody tr")).await.unwrap();
        assert_eq!(rows.len(), ma["coalition"]["candidates"].as_array().unwrap().len());
        assert!(text_of(&c, "#why").await.contains("chose plan"));
        // The steps in time: a row per time step, each action step in its agent's column;
        // rows whose steps run together are marked.
        let span = ma["stats"]["makespan"].as_u64().expect("a coalition plan's makespan");
        let timeline = c.find_all(Locator::Css("#timeline tbody tr")).await.unwrap();
        assert_eq!(timeline.len() as u64, span);
        let acts: Vec<&Value> = ma["steps"].as_array().unwrap().iter().filter(|s| s["kind"] == "action").collect();
        let together = acts
            .iter()
            .filter(|s| acts.iter().filter(|o| o["t"] == s["t"]).count() > 1)
            .map(|s| s["t"].as_u64().unwrap())
            .collect::<std::collections::BTreeSet<_>>();
        let marked = c.find_all(Locator::Css("#timeline tbody tr.together")).await.unwrap();
        assert_eq!(marked.len(), together.len(), "rows of steps that run together");
        for st in &acts {
            let row = &timeline[st["t"].as_u64().unwrap() as usize];
            let k = agents.iter().position(|a| st["agent"] == *a).unwrap();
            let cell = row.find(Locator::Css(&format!("td:nth-child({})", k + 2))).await.unwrap();
            let text = cell.text().await.unwrap();
            assert!(text.contains(&format!("{}. {}", st["index"], st["action"].as_str().unwrap())), "{text} for {st}");
        }
        assert!(text_of(&c, "#makespan").await.contains(&format!("in {span} time step")));
        shot(&c, "07b-coalition").await;

        // Two agents on one map: each has its marker, and at the end each stands where its
        // last step left it.
        // Spatial tasks are posted as JSON objects.
        let spatial_domain: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/spatial/domain.json")).unwrap(),
        )
        .unwrap();
        let crossing: serde_json::Value = serde_json::from_str(&fixture("spatial/two-agents-cross.json")).unwrap();
        let r = server.post_json("/api/tasks", &json!({ "domain": spatial_domain, "problem": crossing }));
        assert_eq!(r.status, 201, "{}", r.text());
        let team = r.json();
        let team_id = team["id"].as_i64().unwrap();
        c.goto(&format!("{base}/plans/{team_id}")).await.unwrap();
        wait_for(&c, "#map-svg").await;
        let steps = team["steps"].as_array().unwrap();
        let end_of = |who: &str| {
            let s = steps.iter().rev().find(|s| s["agent"] == who && s["state"].is_object()).unwrap();
            (s["state"]["x"].as_f64().unwrap(), s["state"]["y"].as_f64().unwrap())
        };
        let n = steps.len();
        slide_to(&c, n).await;
        let others = run_js(&c, "return [...document.querySelectorAll('#map-svg .agent.other')].map(g => [g.dataset.name, g.getAttribute('transform')])").await;
        let others = others.as_array().unwrap();
        assert_eq!(others.len(), 1, "{others:?}");
        let name = others[0][0].as_str().unwrap();
        let (x, y) = end_of(name);
        assert_eq!(others[0][1].as_str().unwrap(), format!("translate({x} {y})"));
        let first = team["coalition"]["agents"][0].as_str().unwrap();
        assert_ne!(name, first);
        assert_eq!(agent_at(&c).await, end_of(first));
        shot(&c, "07c-two-agents").await;

        // A hand-over: each agent's area outlined in its colour, what confines it listed, and
        // after the first agent's put-down the block lies on the hand-over table.
        let handover: serde_json::Value = serde_json::from_str(&fixture("spatial/handover.json")).unwrap();
        let r = server.post_json("/api/tasks", &json!({ "domain": spatial_domain, "problem": handover }));
        assert_eq!(r.status, 201, "{}", r.text());
        let ho = r.json();
        c.goto(&format!("{base}/plans/{}", ho["id"].as_i64().unwrap())).await.unwrap();
        wait_for(&c, "#capabilities").await;
        let areas = run_js(&c, "return [...document.querySelectorAll('#map-svg .area')].map(g => [g.dataset.agent, g.getAttribute('class'), g.querySelectorAll('rect').length])").await;
        assert_eq!(
            areas,
            json!([["r1", "area agent-0", 1], ["r2", "area agent-1", 1]]),
            "each agent's area in its colour"
        );
        let listed = text_of(&c, "#capabilities").await;
        assert!(listed.contains("r1 keeps within the dashed outline in its colour; may carry any block."), "{listed}");
        let put = ho["steps"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["action"] == "put-down")
            .unwrap();
        assert_eq!(put["args"], json!(["block-a", "table-2"]));
        let k = put["index"].as_i64().unwrap();
        slide_to(&c, k).await;
        let block = run_js(&c, "return document.querySelector('#map-svg .block[data-name=\"block-a\"]').getAttribute('transform')").await;
        assert_eq!(block, json!("translate(300 150)"), "block-a on table-2 after the hand-over's put-down");
        shot(&c, "07d-hand-over").await;

        // On a phone's width the plan page fits without sideways scrolling.
        c.set_window_size(390, 844).await.unwrap();
        c.goto(&format!("{base}/plans/{id}")).await.unwrap();
        wait_for(&c, "#map-svg").await;
        let fits = run_js(&c, "return document.documentElement.scrollWidth <= window.innerWidth + 1").await;
        shot(&c, "08-phone").await;
        assert_eq!(fits, json!(true), "the plan page is wider than a phone");

        c.close().await.unwrap();
    });
}
