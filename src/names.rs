//! The one rule for names that become file or directory names (classes, tasks, keypoints,
//! exemplar ids, grippers): 1 to 64 characters from `[a-z0-9_-]`. It rules out `..`, `/`,
//! `\`, empty names, uppercase (case-insensitive file systems would merge `Cup` and `cup`)
//! and anything starting with a dot. Both the store and the class definitions apply it, so
//! it sits below both.

/// Longest name accepted.
pub const MAX_NAME_LEN: usize = 64;

/// What is wrong with `name`, or `None` if it follows the rule.
pub fn name_problem(name: &str) -> Option<String> {
    if name.is_empty() {
        return Some("name is empty".into());
    }
    if name.len() > MAX_NAME_LEN {
        return Some(format!(
            "name is {} bytes long, the limit is {MAX_NAME_LEN}",
            name.len()
        ));
    }
    name.chars()
        .find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || *c == '_' || *c == '-'))
        .map(|c| format!("character {c:?} is not allowed (only a-z, 0-9, '_' and '-')"))
}
