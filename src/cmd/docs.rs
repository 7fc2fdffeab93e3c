//! `docs/commands.md`: every verb, its arguments and their defaults, written from the clap
//! definitions themselves (`pida commands-md > docs/commands.md`), so that the reference cannot
//! drift from the binary; a test of this crate checks that the committed file is current.

use std::fmt::Write as _;

use clap::{Arg, ArgAction, Command};

/// The Markdown reference of `cli` (the root command, with its subcommands).
pub fn markdown(cli: &Command) -> String {
    let mut s = String::from(
        "# The `pida` commands\n\n\
         Written by `pida commands-md` from the command line's own definitions (a test checks that this\n\
         file is current: regenerate it with `cargo run --release -- commands-md > docs/commands.md`).\n\
         `pida <verb> --help` says the same.\n",
    );
    for sub in cli.get_subcommands().filter(|c| !c.is_hide_set()) {
        verb(&mut s, cli.get_name(), sub);
    }
    s
}

fn verb(s: &mut String, parent: &str, c: &Command) {
    let name = format!("{parent} {}", c.get_name());
    let _ = write!(s, "\n## `{name}`\n\n");
    if let Some(about) = c.get_long_about().or(c.get_about()) {
        let _ = writeln!(s, "{about}\n");
    }
    let args: Vec<&Arg> = c
        .get_arguments()
        .filter(|a| !a.is_hide_set() && !matches!(a.get_id().as_str(), "help" | "version"))
        .collect();
    if !args.is_empty() {
        s.push_str("| argument | meaning | default |\n|---|---|---|\n");
        for a in args {
            let _ = writeln!(s, "| `{}` | {} | {} |", spelling(a), meaning(a), default(a));
        }
    }
    // A verb of verbs (`pida campaign run`).
    for sub in c
        .get_subcommands()
        .filter(|c| !c.is_hide_set() && c.get_name() != "help")
    {
        verb(s, &name, sub);
    }
}

/// `--name <VALUE>`, `--flag`, or `<NAME>...` for a positional argument.
fn spelling(a: &Arg) -> String {
    let value = a
        .get_value_names()
        .and_then(|v| v.first())
        .map_or_else(|| a.get_id().as_str().to_uppercase(), ToString::to_string);
    let takes_value = !matches!(
        a.get_action(),
        ArgAction::SetTrue | ArgAction::SetFalse | ArgAction::Count
    );
    let many = matches!(a.get_action(), ArgAction::Append);
    match a.get_long() {
        None => format!("<{value}>{}", if many { "..." } else { "" }),
        Some(long) if !takes_value => format!("--{long}"),
        Some(long) if a.is_require_equals_set() => format!("--{long}[=<{value}>]"),
        Some(long) => format!("--{long} <{value}>{}", if many { " (repeatable)" } else { "" }),
    }
}

fn meaning(a: &Arg) -> String {
    let help = a
        .get_long_help()
        .or(a.get_help())
        .map(ToString::to_string)
        .unwrap_or_default();
    let mut text = help.replace('\n', " ").replace('|', "\\|");
    let values: Vec<String> = a
        .get_possible_values()
        .iter()
        .filter(|v| !v.is_hide_set())
        .map(|v| format!("`{}`", v.get_name()))
        .collect();
    // Flags have the possible values true/false: nothing to say.
    if !values.is_empty() && !matches!(a.get_action(), ArgAction::SetTrue | ArgAction::SetFalse) {
        if !text.is_empty() && !text.ends_with('.') {
            text.push('.');
        }
        let _ = write!(text, " One of {}.", values.join(", "));
    }
    text
}

fn default(a: &Arg) -> String {
    if matches!(a.get_action(), ArgAction::SetTrue | ArgAction::SetFalse) {
        return String::new();
    }
    let d: Vec<String> = a
        .get_default_values()
        .iter()
        .map(|v| v.to_string_lossy().into_owned())
        .collect();
    if d.is_empty() {
        String::new()
    } else {
        format!("`{}`", d.join(","))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn docs_commands_md_is_what_the_definitions_say() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/commands.md");
        let committed = std::fs::read_to_string(path).unwrap_or_default();
        let now = super::markdown(&crate::cli());
        assert!(
            committed == now,
            "docs/commands.md is not current: `cargo run --release -- commands-md > docs/commands.md`"
        );
    }

    /// Every documented verb is one the binary has, and the reference names each of its options.
    #[test]
    fn every_verb_and_option_is_in_the_reference() {
        let cli = crate::cli();
        let md = super::markdown(&cli);
        for verb in cli.get_subcommands().filter(|c| !c.is_hide_set()) {
            assert!(
                md.contains(&format!("## `pida {}`", verb.get_name())),
                "{}",
                verb.get_name()
            );
            for a in verb.get_arguments().filter_map(clap::Arg::get_long) {
                if a != "help" {
                    assert!(md.contains(&format!("`--{a}")), "pida {} --{a}", verb.get_name());
                }
            }
        }
    }
}
