//! The client's gRPC deadline (`grpc-timeout` header, gRPC over HTTP/2 spec).
//!
//! tonic enforces the header itself but answers CANCELLED; the contract promises
//! DEADLINE_EXCEEDED, so PlanGrasp reads the header and races the plan against a slightly
//! shorter timer of its own (the margin makes ours fire first).

use std::time::Duration;

/// Parses a `grpc-timeout` value: at most 8 digits and a unit (H, M, S, m, u, n).
pub fn parse_grpc_timeout(value: &str) -> Option<Duration> {
    if value.len() < 2 || value.len() > 9 {
        return None;
    }
    let (digits, unit) = value.split_at(value.len() - 1);
    if !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u64 = digits.parse().ok()?;
    Some(match unit {
        "H" => Duration::from_secs(n.checked_mul(3600)?),
        "M" => Duration::from_secs(n.checked_mul(60)?),
        "S" => Duration::from_secs(n),
        "m" => Duration::from_millis(n),
        "u" => Duration::from_micros(n),
        "n" => Duration::from_nanos(n),
        _ => return None,
    })
}

/// The budget we give ourselves: the client's timeout less half of it (at most 50 ms), so
/// our DEADLINE_EXCEEDED reaches the client before tonic's CANCELLED. tonic's timer starts
/// when the request arrives, ours only once the handler runs; on a loaded machine that gap
/// was seen to exceed a 1 ms margin, so the margin is generous for short deadlines.
pub fn budget(client_timeout: Duration) -> Duration {
    let margin = (client_timeout / 2).min(Duration::from_millis(50));
    client_timeout.saturating_sub(margin)
}

/// The deadline of a request, if the client set one.
pub fn from_metadata(metadata: &tonic::metadata::MetadataMap) -> Option<Duration> {
    let value = metadata.get("grpc-timeout")?.to_str().ok()?;
    parse_grpc_timeout(value).map(budget)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_unit_and_rejects_garbage() {
        assert_eq!(parse_grpc_timeout("250m"), Some(Duration::from_millis(250)));
        assert_eq!(parse_grpc_timeout("2S"), Some(Duration::from_secs(2)));
        assert_eq!(parse_grpc_timeout("1H"), Some(Duration::from_secs(3600)));
        assert_eq!(parse_grpc_timeout("5000u"), Some(Duration::from_millis(5)));
        assert_eq!(parse_grpc_timeout("123456789m"), None);
        assert_eq!(parse_grpc_timeout("10x"), None);
        assert_eq!(parse_grpc_timeout("m"), None);
        assert_eq!(
            budget(Duration::from_millis(100)),
            Duration::from_millis(50)
        );
        assert_eq!(budget(Duration::from_secs(10)), Duration::from_millis(9950));
    }
}
