//! Closed to strangers, as a user configures it (docs/security.md): user/password, mutual TLS and an
//! access-control list, each admitting the right peers byte-identically and refusing the others with
//! zenoh's reasons named in the bridge's error.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::path::{Path, PathBuf};
use std::time::Duration;

use support::{free_port, ok, pida, short, spawn, tempdir, wait};

/// Writes a zenoh configuration (JSON, which JSON5 reads): peer mode, no multicast, `listen` and
/// `connect`, and `extra` merged at the top level.
fn zenoh_config(
    dir: &Path,
    name: &str,
    listen: &str,
    connect: Option<&str>,
    extra: serde_json::Value,
) -> PathBuf {
    let mut c = serde_json::json!({
        "mode": "peer",
        "scouting": {"multicast": {"enabled": false}, "gossip": {"autoconnect_strategy": "greater-zid"}},
        "listen": {"endpoints": [listen]},
        "connect": {"endpoints": connect.into_iter().collect::<Vec<_>>()},
    });
    for (k, v) in extra.as_object().unwrap() {
        c[k] = v.clone();
    }
    let p = dir.join(format!("{name}.json5"));
    std::fs::write(&p, serde_json::to_string_pretty(&c).unwrap()).unwrap();
    p
}

/// One run of `pida bridge` + `pida peer estimator` + `pida peer controller`, each with its own zenoh
/// configuration: the bridge listens on `ep`, the peers connect to it and listen on `peer_listen`,
/// and `extra[i]` (bridge, estimator, controller) is merged into member i's. Admitted: all succeed
/// and the CSV is byte-identical to the in-process run. Refused: every member named in `reasons`
/// fails, and its output contains the text given with it.
fn secured_case(
    dir: &Path,
    sc: &Path,
    run: &str,
    (ep, peer_listen): (&str, &str),
    extra: [serde_json::Value; 3],
    reasons: Option<&[(usize, &str)]>,
) {
    let [xb, xe, xc] = extra;
    let b = zenoh_config(dir, &format!("{run}-b"), ep, None, xb);
    let e = zenoh_config(dir, &format!("{run}-e"), peer_listen, Some(ep), xe);
    let c = zenoh_config(dir, &format!("{run}-c"), peer_listen, Some(ep), xc);
    let out = dir.join(run);
    let members = [("bridge", &b), ("estimator", &e), ("controller", &c)].map(|(role, cfg)| {
        let mut cmd = pida();
        match role {
            "bridge" => cmd.arg("bridge").arg(sc).arg("--out").arg(&out),
            _ => cmd.args(["peer", role]),
        };
        cmd.args(["--run-id", run, "--startup-timeout", "6", "--zenoh-config"])
            .arg(cfg);
        let child = spawn(&mut cmd);
        if role == "bridge" {
            std::thread::sleep(Duration::from_millis(200));
        }
        child
    });
    let results: Vec<(bool, String)> = members
        .into_iter()
        .zip(["bridge", "estimator", "controller"])
        .map(|(child, what)| wait(child, Duration::from_secs(120), what))
        .collect();
    let all = format!(
        "bridge: {}\nestimator: {}\ncontroller: {}",
        results[0].1, results[1].1, results[2].1
    );
    match reasons {
        None => {
            assert!(results.iter().all(|r| r.0), "{all}");
            let csv = std::fs::read(out.join("step.csv")).unwrap();
            assert!(csv == in_process_csv(sc, dir), "{all}");
        }
        Some(reasons) => {
            for (i, text) in reasons {
                assert!(!results[*i].0, "member {i} got in: {all}");
                assert!(
                    results[*i].1.contains(text),
                    "member {i} does not say `{text}`: {all}"
                );
            }
        }
    }
}

fn in_process_csv(sc: &Path, dir: &Path) -> Vec<u8> {
    let out = dir.join("direct");
    ok(pida()
        .arg("fly")
        .arg(sc)
        .args(["--transport", "in-process", "--out"])
        .arg(&out)
        .output()
        .unwrap());
    std::fs::read(out.join("step.csv")).unwrap()
}

#[test]
fn user_password_admits_the_right_peers_and_the_bridge_names_a_wrong_password() {
    let dir = tempdir("usrpwd");
    let sc = short("step", 1.0, &dir);
    let dict = dir.join("users.txt");
    std::fs::write(
        &dict,
        "bridge:b-secret\nestimator:e-secret\ncontroller:c-secret\n",
    )
    .unwrap();
    let auth = |user: &str, password: &str| {
        serde_json::json!({"transport": {"auth": {"usrpwd": {
            "user": user, "password": password, "dictionary_file": dict.display().to_string()}}}})
    };
    let wrong: &[(usize, &str)] = &[
        (0, "no controller ready"),
        (
            0,
            "authentication (user/password) failed: UsrPwd extension - Recv OpenSyn. Invalid password",
        ),
        (2, "no coordinator for run `pw-bad`"),
    ];
    for (run, password, reasons) in [("pw-ok", "c-secret", None), ("pw-bad", "guess", Some(wrong))] {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let extra = [
            auth("bridge", "b-secret"),
            auth("estimator", "e-secret"),
            auth("controller", password),
        ];
        secured_case(&dir, &sc, run, (&ep, "tcp/127.0.0.1:0"), extra, reasons);
    }
}

/// A CA and one certificate it signed for 127.0.0.1 and localhost (server and client use), as PEM
/// files: (ca.pem, cert.pem, key.pem).
fn certificates(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    use rcgen::{BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair};
    let ca_key = KeyPair::generate().unwrap();
    let mut ca = CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name.push(DnType::CommonName, "pida test CA");
    let ca = ca.self_signed(&ca_key).unwrap();
    let key = KeyPair::generate().unwrap();
    let mut p = CertificateParams::new(vec!["127.0.0.1".to_owned(), "localhost".to_owned()]).unwrap();
    p.distinguished_name.push(DnType::CommonName, "pida peer");
    p.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    let cert = p.signed_by(&key, &ca, &ca_key).unwrap();
    let files = (dir.join("ca.pem"), dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&files.0, ca.pem()).unwrap();
    std::fs::write(&files.1, cert.pem()).unwrap();
    std::fs::write(&files.2, key.serialize_pem()).unwrap();
    files
}

#[test]
fn mutual_tls_admits_certified_peers_and_the_bridge_names_a_missing_certificate() {
    let dir = tempdir("tls");
    let sc = short("step", 1.0, &dir);
    let (ca, cert, key) = certificates(&dir);
    let s = |p: &Path| p.display().to_string();
    // A peer without a certificate of its own: it trusts the CA and connects over TLS, but has
    // nothing to show when the bridge asks for a client certificate.
    let tls = |with_cert: bool| {
        let mut t = serde_json::json!({
            "root_ca_certificate": s(&ca),
            "listen_private_key": s(&key),
            "listen_certificate": s(&cert),
            "enable_mtls": with_cert,
        });
        if with_cert {
            t["connect_private_key"] = s(&key).into();
            t["connect_certificate"] = s(&cert).into();
        }
        serde_json::json!({"transport": {"link": {"tls": t}}})
    };
    let missing: &[(usize, &str)] = &[
        (0, "no controller ready"),
        (0, "TLS handshake failed: peer sent no certificates"),
        (2, "CertificateRequired"),
    ];
    for (run, certified, reasons) in [("tls-ok", true, None), ("tls-bad", false, Some(missing))] {
        let ep = format!("tls/127.0.0.1:{}", free_port());
        let extra = [tls(true), tls(true), tls(certified)];
        secured_case(&dir, &sc, run, (&ep, "tls/127.0.0.1:0"), extra, reasons);
    }
}

#[test]
fn an_access_control_list_passes_the_runs_keys_and_refuses_keys_outside_it() {
    let dir = tempdir("acl");
    let sc = short("step", 1.0, &dir);
    let acl = serde_json::json!({"access_control": {
        "enabled": true,
        "default_permission": "deny",
        "rules": [{
            "id": "the-run",
            "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                         "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"],
            "flows": ["ingress", "egress"],
            "permission": "allow",
            "key_exprs": ["pida/acl-ok/**"],
        }],
        "subjects": [{"id": "anyone"}],
        "policies": [{"rules": ["the-run"], "subjects": ["anyone"]}],
    }});
    let outside: &[(usize, &str)] = &[
        (0, "access control denied"),
        (0, "is unauthorized to"),
        (0, "pida/acl-other/"),
        (1, "no coordinator for run `acl-other`"),
        (2, "no coordinator for run `acl-other`"),
    ];
    // The same list on the bridge for both runs: only acl-ok's keys pass.
    for (run, reasons) in [("acl-ok", None), ("acl-other", Some(outside))] {
        let ep = format!("tcp/127.0.0.1:{}", free_port());
        let none = serde_json::json!({});
        let extra = [acl.clone(), none.clone(), none];
        secured_case(&dir, &sc, run, (&ep, "tcp/127.0.0.1:0"), extra, reasons);
    }
}
