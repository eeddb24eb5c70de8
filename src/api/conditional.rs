//! Conditional and range requests on one representation with a strong `ETag`, as
//! RFC 9110 orders them (§13.2.2): `If-Match` (false: 412), then `If-None-Match`
//! (true: 304 on GET), then `Range`, which `If-Range` can switch off (§13.1.5).
//!
//! - `If-Match` compares strongly (§13.1.1); `If-None-Match` weakly, so `W/"x"`
//!   matches `"x"` (§13.1.2). A malformed `If-Match` matches nothing (the request asked
//!   for a condition it cannot show); a malformed `If-None-Match` is ignored.
//! - `If-Range` applies the range only when its validator is an entity tag that
//!   matches strongly; a date never matches, since no `Last-Modified` is sent.
//! - A `Range` that does not follow the grammar of §14.1.1 (or names another unit, or
//!   an `int-range` whose last position is before its first) is ignored: the whole file
//!   with 200. Only a well-formed single range that no byte satisfies is a 416 (§14.1.2);
//!   several ranges are answered with the whole file, which §14.2 allows.
//!
//! Pure functions of header values: no I/O.

use axum::http::{header, HeaderMap, HeaderName};

/// What to answer once the validators and the range are read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// 200 with the whole file (`None`) or 206 with bytes `first..=last`.
    Send(Option<(u64, u64)>),
    /// 304: `If-None-Match` matched.
    NotModified,
    /// 412: `If-Match` did not match.
    PreconditionFailed,
    /// 416: a well-formed range that no byte of the file satisfies.
    Unsatisfiable,
}

/// The decision for a GET of a file of `len` bytes whose strong tag is `etag`
/// (with its quotes, e.g. `"abc"`).
pub fn decide(headers: &HeaderMap, etag: &str, len: u64) -> Decision {
    if let Some(value) = joined(headers, &header::IF_MATCH) {
        let matched = match parse_tags(&value) {
            Some(Tags::Any) => true,
            Some(Tags::List(tags)) => tags.iter().any(|t| !t.weak && t.opaque == etag),
            None => false,
        };
        if !matched {
            return Decision::PreconditionFailed;
        }
    }
    if let Some(value) = joined(headers, &header::IF_NONE_MATCH) {
        let matched = match parse_tags(&value) {
            Some(Tags::Any) => true,
            Some(Tags::List(tags)) => tags.iter().any(|t| t.opaque == etag),
            None => false,
        };
        if matched {
            return Decision::NotModified;
        }
    }
    let Some(range) = headers.get(header::RANGE).and_then(|v| v.to_str().ok()) else {
        return Decision::Send(None);
    };
    if let Some(validator) = headers.get(header::IF_RANGE) {
        let strong_match = validator
            .to_str()
            .ok()
            .and_then(|v| parse_tags(v.trim()))
            .is_some_and(|tags| match tags {
                Tags::List(tags) => tags.len() == 1 && !tags[0].weak && tags[0].opaque == etag,
                Tags::Any => false,
            });
        if !strong_match {
            return Decision::Send(None);
        }
    }
    match parse_range(range, len) {
        RangeSpec::Ignore => Decision::Send(None),
        RangeSpec::Unsatisfiable => Decision::Unsatisfiable,
        RangeSpec::Bytes(first, last) => Decision::Send(Some((first, last))),
    }
}

/// Every line of a list-valued header, joined with commas (§5.3); `None` if absent or
/// not visible ASCII.
fn joined(headers: &HeaderMap, name: &HeaderName) -> Option<String> {
    let mut parts = Vec::new();
    for v in headers.get_all(name) {
        parts.push(v.to_str().ok()?);
    }
    (!parts.is_empty()).then(|| parts.join(","))
}

#[derive(Debug, PartialEq, Eq)]
struct EntityTag<'a> {
    weak: bool,
    /// The quoted string, quotes included.
    opaque: &'a str,
}

#[derive(Debug, PartialEq, Eq)]
enum Tags<'a> {
    Any,
    List(Vec<EntityTag<'a>>),
}

/// `"*" / #entity-tag` (§13.1.1); `None` if it does not parse. Commas may sit inside
/// an opaque tag, so the list is scanned rather than split.
fn parse_tags(value: &str) -> Option<Tags<'_>> {
    if value.trim() == "*" {
        return Some(Tags::Any);
    }
    let mut tags = Vec::new();
    let mut rest = value;
    loop {
        rest = rest.trim_start_matches([' ', '\t', ',']);
        if rest.is_empty() {
            break;
        }
        let weak = rest.starts_with("W/");
        let quoted = if weak { &rest[2..] } else { rest };
        let body = quoted.strip_prefix('"')?;
        let close = body.find('"')?;
        let opaque = &quoted[..close + 2];
        if !body[..close].bytes().all(is_etagc) {
            return None;
        }
        tags.push(EntityTag { weak, opaque });
        rest = &quoted[close + 2..];
        let after = rest.trim_start_matches([' ', '\t']);
        if !(after.is_empty() || after.starts_with(',')) {
            return None;
        }
        rest = after;
    }
    (!tags.is_empty()).then_some(Tags::List(tags))
}

/// `etagc = %x21 / %x23-7E / obs-text`: visible characters but the quote.
fn is_etagc(b: u8) -> bool {
    b == 0x21 || (0x23..=0x7e).contains(&b) || b >= 0x80
}

/// A `Range` header read against a file of `len` bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RangeSpec {
    /// Not a single well-formed byte range: serve the whole file.
    Ignore,
    /// Well-formed, but no byte of the file is in it.
    Unsatisfiable,
    /// Bytes `first..=last`, both inside the file.
    Bytes(u64, u64),
}

/// `ranges-specifier = range-unit "=" range-set` (§14.1.1), for the `bytes` unit.
pub fn parse_range(value: &str, len: u64) -> RangeSpec {
    let Some((unit, set)) = value.split_once('=') else {
        return RangeSpec::Ignore;
    };
    if !unit.eq_ignore_ascii_case("bytes") {
        return RangeSpec::Ignore;
    }
    // `1#range-spec`: empty list elements are allowed and skipped (§5.6.1).
    let specs: Vec<&str> = set
        .split(',')
        .map(|s| s.trim_matches([' ', '\t']))
        .filter(|s| !s.is_empty())
        .collect();
    let [spec] = specs.as_slice() else {
        return RangeSpec::Ignore;
    };
    let Some((first, last)) = spec.split_once('-') else {
        return RangeSpec::Ignore;
    };
    if first.is_empty() {
        // suffix-range: the final `n` bytes; `-0` or an empty file is unsatisfiable.
        return match digits(last) {
            None => RangeSpec::Ignore,
            Some(0) => RangeSpec::Unsatisfiable,
            Some(_) if len == 0 => RangeSpec::Unsatisfiable,
            Some(n) => RangeSpec::Bytes(len.saturating_sub(n), len - 1),
        };
    }
    let Some(a) = digits(first) else {
        return RangeSpec::Ignore;
    };
    let b = if last.is_empty() {
        u64::MAX
    } else {
        match digits(last) {
            Some(b) if b >= a => b,
            // Not digits, or last-pos before first-pos: an invalid range-spec.
            _ => return RangeSpec::Ignore,
        }
    };
    if a >= len {
        return RangeSpec::Unsatisfiable;
    }
    RangeSpec::Bytes(a, b.min(len - 1))
}

/// `1*DIGIT` as a number, saturating: a position past `u64::MAX` is past any file.
fn digits(text: &str) -> Option<u64> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    Some(text.bytes().fold(0u64, |n, b| {
        n.saturating_mul(10).saturating_add(u64::from(b - b'0'))
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    const TAG: &str = "\"abc\"";

    fn with(pairs: &[(HeaderName, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (name, value) in pairs {
            h.append(name.clone(), HeaderValue::from_str(value).expect("value"));
        }
        h
    }

    #[test]
    fn ranges_follow_the_grammar() {
        use RangeSpec::*;
        assert_eq!(parse_range("bytes=0-9", 100), Bytes(0, 9));
        assert_eq!(parse_range("Bytes=90-", 100), Bytes(90, 99));
        assert_eq!(parse_range("bytes=-10", 100), Bytes(90, 99));
        assert_eq!(parse_range("bytes=-1000", 100), Bytes(0, 99));
        assert_eq!(parse_range("bytes=50-500", 100), Bytes(50, 99));
        assert_eq!(
            parse_range("bytes=0-99999999999999999999999", 100),
            Bytes(0, 99)
        );
        assert_eq!(parse_range("bytes= 5-6 ,", 100), Bytes(5, 6));
        // Well-formed, nothing inside the file.
        assert_eq!(parse_range("bytes=100-", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=100-200", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=-0", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=0-", 0), Unsatisfiable);
        assert_eq!(parse_range("bytes=-5", 0), Unsatisfiable);
        // Malformed or invalid: ignored.
        for bad in [
            "bytes=9-3",
            "bytes=x-3",
            "bytes=+1-2",
            "bytes=1 -2",
            "bytes=",
            "bytes=-",
            "bytes=--1",
            "bytes",
            "bytes 0-1",
            "items=0-1",
            "bytes=0-1,5-6",
            "bytes=1-2-3",
        ] {
            assert_eq!(parse_range(bad, 100), Ignore, "{bad}");
        }
    }

    #[test]
    fn entity_tags_parse_as_lists() {
        assert_eq!(parse_tags("*"), Some(Tags::Any));
        let tags = parse_tags(r#"W/"a,b", "c""#).expect("parses");
        assert_eq!(
            tags,
            Tags::List(vec![
                EntityTag {
                    weak: true,
                    opaque: "\"a,b\""
                },
                EntityTag {
                    weak: false,
                    opaque: "\"c\""
                },
            ])
        );
        for bad in [
            "abc",
            "\"abc",
            "W/abc",
            "\"a\" b",
            "",
            "\"a\"\"b\"",
            "\"a b\"",
        ] {
            assert_eq!(parse_tags(bad), None, "{bad}");
        }
    }

    #[test]
    fn preconditions_in_rfc_order() {
        let d = |pairs: &[(HeaderName, &str)]| decide(&with(pairs), TAG, 100);
        assert_eq!(d(&[]), Decision::Send(None));
        // If-Match: strong comparison; a weak tag or another tag fails.
        assert_eq!(d(&[(header::IF_MATCH, TAG)]), Decision::Send(None));
        assert_eq!(d(&[(header::IF_MATCH, "*")]), Decision::Send(None));
        assert_eq!(
            d(&[(header::IF_MATCH, "\"x\", \"abc\"")]),
            Decision::Send(None)
        );
        assert_eq!(
            d(&[(header::IF_MATCH, "W/\"abc\"")]),
            Decision::PreconditionFailed
        );
        assert_eq!(
            d(&[(header::IF_MATCH, "\"x\"")]),
            Decision::PreconditionFailed
        );
        assert_eq!(
            d(&[(header::IF_MATCH, "garbage")]),
            Decision::PreconditionFailed
        );
        // If-None-Match: weak comparison, over every header line.
        assert_eq!(
            d(&[(header::IF_NONE_MATCH, "W/\"abc\"")]),
            Decision::NotModified
        );
        assert_eq!(
            d(&[
                (header::IF_NONE_MATCH, "\"x\""),
                (header::IF_NONE_MATCH, TAG)
            ]),
            Decision::NotModified
        );
        assert_eq!(d(&[(header::IF_NONE_MATCH, "\"x\"")]), Decision::Send(None));
        assert_eq!(
            d(&[(header::IF_NONE_MATCH, "garbage")]),
            Decision::Send(None)
        );
        // If-Match is evaluated first.
        assert_eq!(
            d(&[(header::IF_MATCH, "\"x\""), (header::IF_NONE_MATCH, TAG)]),
            Decision::PreconditionFailed
        );
        // If-Range: only a strong match keeps the range.
        let range = (header::RANGE, "bytes=0-9");
        assert_eq!(
            d(std::slice::from_ref(&range)),
            Decision::Send(Some((0, 9)))
        );
        assert_eq!(
            d(&[range.clone(), (header::IF_RANGE, TAG)]),
            Decision::Send(Some((0, 9)))
        );
        for validator in [
            "\"x\"",
            "W/\"abc\"",
            "Sat, 01 Jan 2000 00:00:00 GMT",
            "junk",
        ] {
            assert_eq!(
                d(&[range.clone(), (header::IF_RANGE, validator)]),
                Decision::Send(None),
                "{validator}"
            );
        }
        // If-Range with a mismatched validator also drops an unsatisfiable range.
        let outside = (header::RANGE, "bytes=500-");
        assert_eq!(d(std::slice::from_ref(&outside)), Decision::Unsatisfiable);
        assert_eq!(
            d(&[outside, (header::IF_RANGE, "\"x\"")]),
            Decision::Send(None)
        );
    }
}
