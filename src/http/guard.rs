//! Who may talk to the server from a browser: the `Host` must be a name the server answers
//! to (DNS rebinding: a page of `evil.example` resolved to 127.0.0.1 sends `Host:
//! evil.example`) → 421; a write whose `Origin` is another site (a page the user visits
//! posting to the local server) → 403. Clients that are not browsers send no `Origin`.

use super::{ApiError, AppState};
use axum::extract::{Request, State};
use axum::http::{Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::SocketAddr;

/// The `Host` names a server answers to.
#[derive(Clone, Debug, Default)]
pub enum HostPolicy {
    /// Any (a server bound to all interfaces, without `--allowed-hosts`).
    #[default]
    Any,
    /// Only these, in lower case: `name:port`, or `name` for any port.
    Only(Vec<String>),
}

impl HostPolicy {
    /// The policy of a server bound to `addr` with the extra names `allowed`: a loopback
    /// server answers to localhost, 127.0.0.1 and [::1] with its port, and to `allowed`; any
    /// other answers to `allowed` when given, else to any name.
    pub fn for_bind(addr: SocketAddr, allowed: &[String]) -> HostPolicy {
        let mut names: Vec<String> = allowed
            .iter()
            .map(|h| h.trim().to_ascii_lowercase())
            .filter(|h| !h.is_empty())
            .collect();
        if addr.ip().is_loopback() {
            let port = addr.port();
            for n in ["localhost", "127.0.0.1", "[::1]"] {
                names.push(format!("{n}:{port}"));
                if port == 80 {
                    names.push(n.to_string());
                }
            }
        } else if names.is_empty() {
            return HostPolicy::Any;
        }
        HostPolicy::Only(names)
    }

    /// Whether `authority` (`name[:port]`, as in `Host` or an origin) is one of the names.
    pub fn allows(&self, authority: &str) -> bool {
        match self {
            HostPolicy::Any => true,
            HostPolicy::Only(names) => {
                let a = authority.trim().to_ascii_lowercase();
                let name = strip_port(&a);
                // An entry without a port allows the name on any port.
                names.iter().any(|n| *n == a || (strip_port(n) == n && n == name))
            }
        }
    }
}

/// `name` of `name:port` (`[v6]` of `[v6]:port`).
fn strip_port(a: &str) -> &str {
    match a.rfind(':') {
        Some(i) if !a[i..].contains(']') && (a.starts_with('[') || !a[..i].contains(':')) => &a[..i],
        _ => a,
    }
}

/// The authority (`host[:port]`) of an `Origin` value (`scheme://host[:port]`); `None` for
/// `null` or anything else that is not an origin.
fn origin_authority(origin: &str) -> Option<&str> {
    let (_, rest) = origin.split_once("://")?;
    (!rest.is_empty() && !rest.contains('/')).then_some(rest)
}

pub(super) async fn check(State(s): State<AppState>, req: Request, next: Next) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
        .or_else(|| req.uri().authority().map(|a| a.to_string()));
    let policy = &s.cfg.allowed_hosts;
    match &host {
        Some(h) if policy.allows(h) => {}
        Some(h) => {
            return ApiError::MisdirectedHost(format!(
                "this server does not answer to the host '{h}' (see --allowed-hosts)"
            ))
            .into_response();
        }
        None if matches!(policy, HostPolicy::Any) => {}
        None => return ApiError::MisdirectedHost("the request names no Host".into()).into_response(),
    }
    if !matches!(*req.method(), Method::GET | Method::HEAD | Method::OPTIONS)
        && let Some(origin) = req.headers().get(header::ORIGIN)
    {
        let origin = origin.to_str().unwrap_or("");
        // Same origin: the page was served by this server under the name it asked for.
        let same = origin_authority(origin)
            .is_some_and(|a| host.as_deref().is_some_and(|h| a.eq_ignore_ascii_case(h)) || policy.allows_named(a));
        if !same {
            return ApiError::Forbidden(format!(
                "a write from the origin '{origin}' is refused: only pages of this server may write"
            ))
            .into_response();
        }
    }
    next.run(req).await
}

impl HostPolicy {
    /// Whether `authority` is one of the names given explicitly (`Any` names none).
    fn allows_named(&self, authority: &str) -> bool {
        matches!(self, HostPolicy::Only(_)) && self.allows(authority)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_names_with_the_port_and_the_allowed_ones() {
        let p = HostPolicy::for_bind(
            "127.0.0.1:8080".parse().unwrap(),
            &["Planner.Lan".into(), "x.io:9".into()],
        );
        for ok in [
            "localhost:8080",
            "127.0.0.1:8080",
            "[::1]:8080",
            "LOCALHOST:8080",
            "planner.lan",
            "planner.lan:1",
            "x.io:9",
        ] {
            assert!(p.allows(ok), "{ok}");
        }
        for bad in [
            "evil.example:8080",
            "localhost:8081",
            "127.0.0.1",
            "x.io:8",
            "x.io",
            "localhost.evil:8080",
        ] {
            assert!(!p.allows(bad), "{bad}");
        }
        assert!(matches!(
            HostPolicy::for_bind("0.0.0.0:80".parse().unwrap(), &[]),
            HostPolicy::Any
        ));
        let named = HostPolicy::for_bind("0.0.0.0:80".parse().unwrap(), &["a.b".into()]);
        assert!(named.allows("a.b:80") && !named.allows("c.d"));
    }

    #[test]
    fn origins_and_ports() {
        assert_eq!(origin_authority("http://localhost:8080"), Some("localhost:8080"));
        assert_eq!(origin_authority("null"), None);
        assert_eq!(origin_authority("http://a/b"), None);
        assert_eq!(strip_port("[::1]:80"), "[::1]");
        assert_eq!(strip_port("[::1]"), "[::1]");
        assert_eq!(strip_port("a:1"), "a");
    }
}
