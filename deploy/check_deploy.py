#!/usr/bin/env python3
"""Checks the deployment files without a container engine: the Dockerfile's
stages, the compose file's services and the Kubernetes manifests' fields
(deploy/README.md says what each must have). Exit 0 when all hold; every
failure is printed with the file and the object it is about."""
import re
import sys
from pathlib import Path

import yaml

here = Path(__file__).resolve().parent
errors = []


def need(cond, where, what):
    if not cond:
        errors.append(f"{where}: {what}")


def check_dockerfile(path):
    text = path.read_text()
    stages = re.findall(r"^FROM\s+(\S+)(?:\s+AS\s+(\S+))?", text, re.M | re.I)
    need(len(stages) >= 2, path.name, "needs a build and a runtime stage")
    need(all(s[0].startswith("debian:12") for s in stages), path.name, "every stage on Debian 12")
    need("install-deps.sh" in text.split("FROM")[1], path.name, "build stage installs deploy/install-deps.sh")
    runtime = text.split("FROM")[-1]
    users = re.findall(r"^USER\s+(\S+)", runtime, re.M)
    need(users and users[-1] not in ("root", "0"), path.name, "runtime stage runs as a non-root user")
    need("HEALTHCHECK" in runtime, path.name, "runtime stage has a HEALTHCHECK")
    for b in ("treeray", "treeray-node", "treeray-coordinator"):
        need(re.search(rf"/build/bin/{b}\b", runtime), path.name, f"runtime stage holds {b}")


def check_compose(path):
    doc = yaml.safe_load(path.read_text())
    services = doc.get("services", {})
    need("coordinator" in services, path.name, "a coordinator service")
    nodes = sorted(k for k in services if k.startswith("node"))
    need(nodes == [f"node{k}" for k in range(1, 8)], path.name, f"nodes node1..node7, got {nodes}")
    for name, s in services.items():
        where = f"{path.name}: services.{name}"
        need("healthcheck" in s, where, "healthcheck")
        need(s.get("restart") in ("always", "unless-stopped", "on-failure"), where, "restart policy")
        need(any(":/scenes" in v for v in s.get("volumes", [])), where, "the scenes volume at /scenes")
        if name == "coordinator":
            need(s.get("ports"), where, "publishes its port")
            need("--nodes" in s.get("command", []), where, "--nodes")
        else:
            need(not s.get("ports"), where, "publishes no port (only the coordinator does)")
            cmd = s.get("command", [])
            k = name[len("node"):]
            need("--slot" in cmd and cmd[cmd.index("--slot") + 1] == k, where, f"--slot {k}")
            need("--coordinator" in cmd, where, "--coordinator")


def container(obj):
    return obj["spec"]["template"]["spec"]["containers"][0]


def check_probes_and_resources(c, where, port):
    for probe in ("readinessProbe", "livenessProbe"):
        p = c.get(probe, {})
        need(p.get("grpc", {}).get("port") == port, where, f"{probe} on the gRPC health service at port {port}")
    need(c.get("resources", {}).get("requests", {}).get("cpu") and c["resources"]["requests"].get("memory"),
         where, "resource requests for cpu and memory")


def check_k8s(folder):
    objs = []
    for f in sorted(folder.glob("*.yaml")):
        for o in yaml.safe_load_all(f.read_text()):
            if o:
                need("apiVersion" in o and "kind" in o and "name" in o.get("metadata", {}), f.name,
                     "apiVersion, kind and metadata.name")
                objs.append((f.name, o))
    by_kind = {}
    for f, o in objs:
        by_kind.setdefault(o["kind"], []).append((f, o))
    sts = [o for _, o in by_kind.get("StatefulSet", [])]
    need(len(sts) == 1, "k8s", "one StatefulSet for the nodes")
    deps = [o for _, o in by_kind.get("Deployment", [])]
    need(len(deps) == 1, "k8s", "one Deployment for the coordinator")
    services = {o["metadata"]["name"]: o for _, o in by_kind.get("Service", [])}
    if sts:
        s = sts[0]
        where = f"StatefulSet {s['metadata']['name']}"
        c = container(s)
        need("--slot_from_ordinal" in c.get("args", []), where, "slot from the pod ordinal (--slot_from_ordinal)")
        need(any(a.startswith("--advertise=$(POD_NAME).") for a in c.get("args", [])), where,
             "advertises its stable pod DNS name")
        check_probes_and_resources(c, where, 7000)
        hs = services.get(s["spec"].get("serviceName"))
        need(hs is not None and hs["spec"].get("clusterIP") == "None", where, "a headless Service as serviceName")
    if deps:
        d = deps[0]
        where = f"Deployment {d['metadata']['name']}"
        c = container(d)
        check_probes_and_resources(c, where, 7100)
        args = c.get("args", [])
        need("--nodes" in args, where, "--nodes")
        if sts and "--nodes" in args:
            need(int(args[args.index("--nodes") + 1]) == sts[0]["spec"]["replicas"], where,
                 "--nodes equal to the node StatefulSet's replicas")
        need(any(o["spec"].get("selector") == d["spec"]["selector"]["matchLabels"] and o["spec"].get("clusterIP") != "None"
                 for o in services.values()), where, "a Service for the coordinator")


TLS_FLAGS = ("--tls-cert", "--tls-key", "--tls-ca")


def has_flags(args, flags):
    return all(any(a == f or a.startswith(f + "=") for a in args) for f in flags)


def check_tls_overlays():
    # Compose: every service gets the TLS flags and its secrets; the
    # coordinator the token too; health checks with the certificate.
    doc = yaml.safe_load((here / "docker-compose.tls.yml").read_text())
    base = yaml.safe_load((here / "docker-compose.yml").read_text())
    need(set(doc.get("services", {})) == set(base.get("services", {})), "docker-compose.tls.yml",
         "overrides every service of docker-compose.yml")
    for name, svc in doc.get("services", {}).items():
        where = f"docker-compose.tls.yml {name}"
        need(has_flags(svc.get("command", []), TLS_FLAGS), where, "--tls-cert, --tls-key and --tls-ca")
        need(has_flags(svc.get("healthcheck", {}).get("test", []), TLS_FLAGS), where, "a health check over TLS")
        if name == "coordinator":
            need("--token-file" in svc.get("command", []), where, "--token-file")
        base_cmd = base["services"].get(name, {}).get("command", [])
        if "--slot" in base_cmd:
            need(svc["command"][:len(base_cmd)] == base_cmd, where, "the base command, then the TLS flags")
    # Kubernetes: the kustomize overlay's patches add the flags and mount the Secret.
    k = here / "k8s" / "tls"
    kust = yaml.safe_load((k / "kustomization.yaml").read_text())
    for patch in kust.get("patches", []):
        o = yaml.safe_load((k / patch["path"]).read_text())
        where = f"k8s/tls/{patch['path']}"
        c = container(o)
        need(has_flags(c.get("args", []), TLS_FLAGS), where, "--tls-cert, --tls-key and --tls-ca")
        need(any(v.get("secret", {}).get("secretName") == "treeray-tls" for v in o["spec"]["template"]["spec"]["volumes"]),
             where, "the Secret treeray-tls as a volume")
        for probe in ("readinessProbe", "livenessProbe"):
            need(has_flags(c.get(probe, {}).get("exec", {}).get("command", []), TLS_FLAGS), where,
                 f"{probe} over TLS (Kubernetes' gRPC probe is plaintext)")


check_dockerfile(here / "Dockerfile")
check_tls_overlays()
check_compose(here / "docker-compose.yml")
check_k8s(here / "k8s")
for e in errors:
    print("check_deploy:", e)
print(f"check_deploy: {'FAILED' if errors else 'ok'} (Dockerfile, docker-compose.yml, k8s/*.yaml)")
sys.exit(1 if errors else 0)
