//! Bearer tokens and tenants.
//!
//! A tokens file (`--tokens FILE`) holds one `tenant:sha256-hex-of-token` a
//! line; blank lines and lines starting with `#` are skipped. A tenant may
//! have several tokens (rotation); a token belongs to one tenant. The file
//! holds digests only, so reading it does not reveal a token. Tokens are
//! meant to be long random strings (`openssl rand -hex 32`), for which a
//! plain SHA-256 is the right digest: a slow password hash such as argon2
//! protects guessable secrets, and would make every request pay for it.
//!
//! A request to a `/v1` route must carry `Authorization: Bearer <token>`.
//! Its digest is compared with every digest of the file in constant time
//! (no early exit, no data-dependent branch), so the answer's timing tells
//! nothing about how close a guess came. The tenant it names goes into the
//! request's extensions as [`Tenant`], and every job route sees only that
//! tenant's jobs. Without a tokens file every request is
//! [`ANONYMOUS_TENANT`]'s (allowed on a loopback address, or with
//! `--insecure-no-auth`).

use std::path::Path;
use std::sync::Arc;

use axum::extract::{FromRequestParts, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::Response;
use sha2::{Digest, Sha256};
use subtle::{ConditionallySelectable, ConstantTimeEq};

use super::AppState;
use super::error::ApiError;
use crate::jobs::ANONYMOUS_TENANT;

/// The tenant a request acts for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tenant(pub String);

impl<S: Send + Sync> FromRequestParts<S> for Tenant {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        _state: &S,
    ) -> Result<Self, Self::Rejection> {
        parts
            .extensions
            .get::<Tenant>()
            .cloned()
            .ok_or_else(|| ApiError::internal("the route has no authentication layer"))
    }
}

/// Longest tenant name.
pub const MAX_TENANT_LEN: usize = 64;

/// Why a tokens file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum TokensError {
    #[error("cannot read the tokens file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("tokens file line {line}: {message}")]
    Line { line: usize, message: String },
    #[error("the tokens file has no tokens")]
    Empty,
}

/// The tokens of a tokens file: (tenant, SHA-256 of the token).
#[derive(Clone, Debug)]
pub struct Tokens {
    entries: Vec<(String, [u8; 32])>,
}

/// SHA-256 of `bytes`.
pub fn sha256(bytes: &[u8]) -> [u8; 32] {
    Sha256::digest(bytes).into()
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn parse_hex32(s: &str) -> Option<[u8; 32]> {
    if s.len() != 64 || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, byte) in out.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

/// A tenant name: 1 to [`MAX_TENANT_LEN`] of `A-Z a-z 0-9 . _ -`.
pub fn valid_tenant(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_TENANT_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

impl Tokens {
    /// Reads a tokens file (see the module documentation).
    pub fn load(path: &Path) -> Result<Tokens, TokensError> {
        let text = std::fs::read_to_string(path).map_err(|source| TokensError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Tokens::parse(&text)
    }

    /// Parses the text of a tokens file; an error names the line at fault.
    pub fn parse(text: &str) -> Result<Tokens, TokensError> {
        let mut entries: Vec<(String, [u8; 32])> = Vec::new();
        for (k, raw) in text.lines().enumerate() {
            let line = k + 1;
            let fault = |message: String| TokensError::Line { line, message };
            let l = raw.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            let (tenant, digest) = l
                .split_once(':')
                .ok_or_else(|| fault("expected tenant:sha256-hex-of-token".into()))?;
            let (tenant, digest) = (tenant.trim(), digest.trim());
            if !valid_tenant(tenant) {
                return Err(fault(format!(
                    "'{tenant}' is not a tenant name (1 to {MAX_TENANT_LEN} of A-Z a-z 0-9 . _ -)"
                )));
            }
            let digest = parse_hex32(digest).ok_or_else(|| {
                fault("the digest must be 64 hex digits (the SHA-256 of the token)".into())
            })?;
            if let Some((other, _)) = entries.iter().find(|(_, d)| *d == digest) {
                return Err(fault(format!(
                    "this token is already listed for tenant '{other}'"
                )));
            }
            entries.push((tenant.to_string(), digest));
        }
        if entries.is_empty() {
            return Err(TokensError::Empty);
        }
        Ok(Tokens { entries })
    }

    /// The tenant whose token this is. Every entry is compared, in constant
    /// time, whatever matches.
    pub fn tenant_of(&self, token: &str) -> Option<&str> {
        let digest = sha256(token.as_bytes());
        let mut found = subtle::Choice::from(0u8);
        let mut index = 0u64;
        for (k, (_, d)) in self.entries.iter().enumerate() {
            let hit = d.ct_eq(&digest);
            index = u64::conditional_select(&index, &(k as u64), hit);
            found |= hit;
        }
        bool::from(found).then(|| self.entries[index as usize].0.as_str())
    }
}

/// How the API authenticates requests.
#[derive(Clone, Debug)]
pub enum Auth {
    /// No tokens: every request is [`ANONYMOUS_TENANT`]'s.
    Open,
    /// Bearer tokens from a tokens file.
    Tokens(Arc<Tokens>),
}

impl Auth {
    /// The tenant of a request with these headers, or the 401 problem.
    pub fn tenant(&self, headers: &axum::http::HeaderMap) -> Result<Tenant, ApiError> {
        let tokens = match self {
            Auth::Open => return Ok(Tenant(ANONYMOUS_TENANT.to_string())),
            Auth::Tokens(t) => t,
        };
        let Some(value) = headers.get(header::AUTHORIZATION) else {
            return Err(ApiError::unauthorized(
                "missing-token",
                "this route needs `Authorization: Bearer <token>`",
                None,
            ));
        };
        let token = value
            .to_str()
            .ok()
            .and_then(|v| {
                let (scheme, rest) = v.trim().split_once(' ')?;
                scheme.eq_ignore_ascii_case("bearer").then(|| rest.trim())
            })
            .filter(|t| !t.is_empty())
            .ok_or_else(|| {
                ApiError::unauthorized(
                    "invalid-token",
                    "the Authorization header must be `Bearer <token>`",
                    Some("invalid_request"),
                )
            })?;
        tokens
            .tenant_of(token)
            .map(|t| Tenant(t.to_string()))
            .ok_or_else(|| {
                ApiError::unauthorized(
                    "invalid-token",
                    "the bearer token is not valid",
                    Some("invalid_token"),
                )
            })
    }
}

/// Middleware of the authenticated routes: the request's [`Tenant`] into its
/// extensions, or a 401 problem before anything else (the body is not read).
pub async fn require_tenant(
    State(state): State<AppState>,
    mut req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let tenant = match state.auth.tenant(req.headers()) {
        Ok(t) => t,
        Err(e) => {
            use axum::response::IntoResponse;
            let mut res = e.into_response();
            // the body, if any, stays unread: the connection closes after this
            let has_body = req
                .headers()
                .get(header::CONTENT_LENGTH)
                .is_some_and(|v| v.as_bytes() != b"0")
                || req.headers().contains_key(header::TRANSFER_ENCODING);
            if has_body {
                res.headers_mut().insert(
                    header::CONNECTION,
                    axum::http::HeaderValue::from_static("close"),
                );
            }
            return Ok(res);
        }
    };
    req.extensions_mut().insert(tenant);
    Ok(next.run(req).await)
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::{HeaderMap, HeaderValue};

    const ALICE: &str = "alice-token-0123456789abcdef";
    const BOB: &str = "bob-token-fedcba9876543210";

    fn tokens() -> Tokens {
        let text = format!(
            "# tenants\n\nacme:{}\n  globex : {}\nacme:{}\n",
            hex(&sha256(ALICE.as_bytes())),
            hex(&sha256(BOB.as_bytes())),
            hex(&sha256(b"acme-second-token")),
        );
        Tokens::parse(&text).unwrap()
    }

    #[test]
    fn sha256_of_a_known_string() {
        // FIPS 180-2 test vector
        assert_eq!(
            hex(&sha256(b"abc")),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }

    #[test]
    fn a_token_names_its_tenant() {
        let t = tokens();
        assert_eq!(t.tenant_of(ALICE), Some("acme"));
        assert_eq!(t.tenant_of(BOB), Some("globex"));
        assert_eq!(t.tenant_of("acme-second-token"), Some("acme"));
        assert_eq!(t.tenant_of("nobody"), None);
        assert_eq!(t.tenant_of(""), None);
        // the digest itself is not a token
        assert_eq!(t.tenant_of(&hex(&sha256(ALICE.as_bytes()))), None);
    }

    #[test]
    fn bad_lines_are_named() {
        let digest = hex(&sha256(b"x"));
        for (text, line, needle) in [
            ("acme".to_string(), 1, "expected tenant:"),
            (format!("# c\nac me:{digest}"), 2, "not a tenant name"),
            (format!(":{digest}"), 1, "not a tenant name"),
            ("acme:abc".to_string(), 1, "64 hex digits"),
            (format!("acme:{}", &digest[..63]), 1, "64 hex digits"),
            (format!("acme:{}zz", &digest[..62]), 1, "64 hex digits"),
            (
                format!("a:{digest}\nb:{digest}"),
                2,
                "already listed for tenant 'a'",
            ),
            (
                format!("{}:{digest}", "t".repeat(65)),
                1,
                "not a tenant name",
            ),
        ] {
            match Tokens::parse(&text) {
                Err(TokensError::Line { line: l, message }) => {
                    assert_eq!(l, line, "{text}");
                    assert!(message.contains(needle), "{text}: {message}");
                }
                other => panic!("{text}: expected a line error, got {other:?}"),
            }
        }
        assert!(matches!(
            Tokens::parse("# only comments\n\n"),
            Err(TokensError::Empty)
        ));
        assert!(matches!(
            Tokens::load(Path::new("/nonexistent/tokens")),
            Err(TokensError::Read { .. })
        ));
    }

    #[test]
    fn the_authorization_header() {
        let auth = Auth::Tokens(Arc::new(tokens()));
        let with = |v: &str| {
            let mut h = HeaderMap::new();
            h.insert(header::AUTHORIZATION, HeaderValue::from_str(v).unwrap());
            auth.tenant(&h)
        };
        assert_eq!(with(&format!("Bearer {ALICE}")).unwrap().0, "acme");
        assert_eq!(with(&format!("bearer  {BOB} ")).unwrap().0, "globex");
        for bad in [
            format!("Basic {ALICE}"),
            "Bearer".to_string(),
            "Bearer ".to_string(),
            "Bearer wrong".to_string(),
            ALICE.to_string(),
        ] {
            let e = with(&bad).unwrap_err();
            assert_eq!(e.status(), 401, "{bad}");
            assert!(e.0.kind.ends_with("invalid-token"), "{bad}");
        }
        let e = auth.tenant(&HeaderMap::new()).unwrap_err();
        assert_eq!(e.status(), 401);
        assert!(e.0.kind.ends_with("missing-token"));
        // without tokens, everyone is the anonymous tenant
        assert_eq!(
            Auth::Open.tenant(&HeaderMap::new()).unwrap().0,
            ANONYMOUS_TENANT
        );
    }
}
