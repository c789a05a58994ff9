# NOT RUN HERE (no Envoy on these machines). gRPC in on :50051, out to the two replicas with a
# ring hash on the `x-robot-id` request metadata: every call of one robot, OpenSession
# included, reaches the same replica, so its in-memory sessions are found. A robot that sends
# no x-robot-id is balanced at random per call, and its session calls can land on a replica
# that does not hold the session (NOT_FOUND). When a replica leaves the ring, only the robots
# hashed to it move, and their open sessions are lost (they open new ones).
static_resources:
  listeners:
    - name: grpc
      address: { socket_address: { address: 0.0.0.0, port_value: 50051 } }
      filter_chains:
        - filters:
            - name: envoy.filters.network.http_connection_manager
              typed_config:
                "@type": type.googleapis.com/envoy.extensions.filters.network.http_connection_manager.v3.HttpConnectionManager
                stat_prefix: grpc
                codec_type: AUTO
                route_config:
                  virtual_hosts:
                    - name: keygrasp
                      domains: ["*"]
                      routes:
                        - match: { prefix: "/" }
                          route:
                            cluster: keygrasp
                            timeout: 0s
                            hash_policy:
                              - header: { header_name: x-robot-id }
                http_filters:
                  - name: envoy.filters.http.router
                    typed_config:
                      "@type": type.googleapis.com/envoy.extensions.filters.http.router.v3.Router
  clusters:
    - name: keygrasp
      type: STRICT_DNS
      lb_policy: RING_HASH
      typed_extension_protocol_options:
        envoy.extensions.upstreams.http.v3.HttpProtocolOptions:
          "@type": type.googleapis.com/envoy.extensions.upstreams.http.v3.HttpProtocolOptions
          explicit_http_config: { http2_protocol_options: {} }
      health_checks:
        - timeout: 1s
          interval: 2s
          unhealthy_threshold: 2
          healthy_threshold: 1
          grpc_health_check: {}
      load_assignment:
        cluster_name: keygrasp
        endpoints:
          - lb_endpoints:
              - endpoint: { address: { socket_address: { address: keygrasp-a, port_value: 50051 } } }
              - endpoint: { address: { socket_address: { address: keygrasp-b, port_value: 50051 } } }
admin:
  address: { socket_address: { address: 0.0.0.0, port_value: 9901 } }
