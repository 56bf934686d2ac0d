//! `feedtta user`: the people who may use a server's sessions, each with a key and a role.

use std::io::Read;

use anyhow::Context;
use clap::{Args, Subcommand};

use feedtta::people::{Role, Roster, key_from};

use super::args::{SessionsDir, UsageError};

#[derive(Debug, Args)]
pub struct UserArgs {
    #[command(subcommand)]
    pub command: UserCommand,
}

#[derive(Debug, Subcommand)]
pub enum UserCommand {
    /// Add a person with a role and print their sign-in link (it holds their key, shown
    /// only now).
    Add(AddArgs),
    /// List the people on the roster: name, role, when added.
    List(ListArgs),
    /// Take a person off the roster: their key fails at the server's next request.
    Revoke(RevokeArgs),
}

#[derive(Debug, Args)]
pub struct AddArgs {
    /// The person's name, as their answers are recorded.
    pub name: String,
    /// annotator (answers; undoes and relabels their own), reviewer (also sees agreement,
    /// retracts and reapplies people, relabels anyone's) or admin (also creates, branches,
    /// reverts, exports with the truth).
    #[arg(long, default_value = "annotator")]
    pub role: String,
    #[command(flatten)]
    pub dir: SessionsDir,
    /// The address the server is reached at, for the link.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: String,
}

#[derive(Debug, Args)]
pub struct ListArgs {
    #[command(flatten)]
    pub dir: SessionsDir,
}

#[derive(Debug, Args)]
pub struct RevokeArgs {
    /// The person's name, as `user list` shows it.
    pub name: String,
    #[command(flatten)]
    pub dir: SessionsDir,
}

/// The sessions directory, which must exist: a typo in `--sessions` would otherwise make a
/// roster no server reads, and print a link that never works.
fn existing(dir: &SessionsDir) -> anyhow::Result<std::path::PathBuf> {
    let root = dir.root();
    if !root.is_dir() {
        return Err(UsageError(format!(
            "no sessions directory {} (give the one `feedtta serve --sessions` uses; `serve` makes it)",
            root.display()
        ))
        .into());
    }
    Ok(root)
}

/// 256 random bits from the operating system.
fn random_key() -> anyhow::Result<String> {
    let mut bytes = [0u8; 32];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .context("reading /dev/urandom for a key")?;
    Ok(key_from(&bytes))
}

pub fn run(a: &UserArgs) -> anyhow::Result<()> {
    match &a.command {
        UserCommand::Add(a) => {
            let role: Role = a
                .role
                .parse()
                .map_err(|e| UsageError(format!("--role: {e}")))?;
            // An address with a scheme (a proxy's `https://…`) is taken as it is written.
            if a.addr.is_empty() || a.addr.chars().any(|c| c.is_whitespace() || c == '?') {
                return Err(UsageError(format!("--addr `{}`: expected HOST:PORT", a.addr)).into());
            }
            let host = a.addr.split("://").last().unwrap_or_default();
            if host.starts_with("0.0.0.0") || host.starts_with("[::]") {
                return Err(UsageError(format!(
                    "--addr `{}` is where a server listens, not an address a browser opens: give the host name or IP people reach the server at (`--addr lab.example:8080`)",
                    a.addr
                ))
                .into());
            }
            let base = match a.addr.contains("://") {
                true => a.addr.trim_end_matches('/').to_string(),
                false => format!("http://{}", a.addr),
            };
            let root = existing(&a.dir)?;
            let key = random_key()?;
            let person = Roster::add(&root, &a.name, role, &key)
                .map_err(|e| UsageError(format!("user add: {e}")))?;
            println!(
                "added {} ({}) to {}",
                person.name,
                person.role,
                root.display()
            );
            println!("sign-in link (holds the key; shown only now, send it to them alone):");
            println!("  {base}/?key={key}");
            println!("API clients send: Authorization: Bearer {key}");
            println!(
                "(the link's address is --addr, {}: give the one people reach the server at)",
                a.addr
            );
            Ok(())
        }
        UserCommand::List(a) => {
            let root = existing(&a.dir)?;
            let roster = Roster::load(&root)?;
            if roster.people().is_empty() {
                println!(
                    "nobody on the roster in {} (`feedtta user add NAME --role ROLE`)",
                    root.display()
                );
            }
            for p in roster.people() {
                println!("{:<24} {:<10} added {}", p.name, p.role.name(), p.added);
            }
            Ok(())
        }
        UserCommand::Revoke(a) => {
            let root = existing(&a.dir)?;
            let p = Roster::revoke(&root, &a.name).map_err(|e| {
                // `ANA` for `ana`: say whom they may have meant.
                let near = Roster::load(&root)
                    .ok()
                    .and_then(|r| r.reading_as(&a.name).map(|p| p.name.clone()));
                match near {
                    Some(n) => UsageError(format!("user revoke: {e} (did you mean `{n}`?)")),
                    None => UsageError(format!("user revoke: {e}")),
                }
            })?;
            println!(
                "revoked {} ({}): their key fails from the server's next request; to give them a new one, `feedtta user add {} --role {}`",
                p.name, p.role, p.name, p.role
            );
            Ok(())
        }
    }
}
