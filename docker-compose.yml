# The station as containers: one image, one command per service, one volume for the data
# (SQLite database, model artifacts, logs). Set MYOREACH_STATION_TOKEN (the station secret,
# the relay's alone) and MYOREACH_JWT_SECRET (at least 32 bytes each, e.g.
# `openssl rand -base64 48`) in a .env file next to this one, then append each process's own
# relay credential: `MYOREACH_STATION_TOKEN=... myoreach station-credentials >> .env` (a
# credential lets a process say hello only as its own roles). Then `docker compose up`. The control-loop services (relay, robot,
# host, virtual patient) may raise their CPU priority (nice -10): they get CAP_SYS_NICE.
# Inside the compose network the relay binds all interfaces; ports are published on the
# host's loopback only, as the processes do when run directly.
x-myoreach: &myoreach
  build: .
  image: myoreach:latest
  restart: unless-stopped
  volumes:
    - myoreach-data:/data
  environment: &env
    MYOREACH_DATA_DIR: /data
    MYOREACH_DATABASE_URL: sqlite:////data/myoreach.db
    MYOREACH_RELAY_HOST: relay
    MYOREACH_RELAY_PORT: "8765"
    MYOREACH_JWT_SECRET: ${MYOREACH_JWT_SECRET:?set MYOREACH_JWT_SECRET in .env}
    MYOREACH_MAINS_HZ: ${MYOREACH_MAINS_HZ:-50}

services:
  migrate:
    <<: *myoreach
    restart: "no"
    command: ["db", "upgrade"]

  relay:
    <<: *myoreach
    command: ["relay"]
    cap_add: [SYS_NICE]
    environment:
      <<: *env
      MYOREACH_RELAY_HOST: 0.0.0.0
      MYOREACH_STATION_TOKEN: ${MYOREACH_STATION_TOKEN:?set MYOREACH_STATION_TOKEN in .env}

  robot:
    <<: *myoreach
    command: ["robot-process", "--mode", "open-loop"]
    environment:
      <<: *env
      MYOREACH_STATION_TOKEN: ${MYOREACH_ROBOT_CREDENTIAL:?run myoreach station-credentials into .env}
    cap_add: [SYS_NICE]
    depends_on: [relay]

  host:
    <<: *myoreach
    # The patient whose registered L/M/R models classify the EMG stream.
    command: ["host-process", "--patient-id", "${MYOREACH_PATIENT_ID:-1}"]
    environment:
      <<: *env
      MYOREACH_STATION_TOKEN: ${MYOREACH_HOST_CREDENTIAL:?run myoreach station-credentials into .env}
    cap_add: [SYS_NICE]
    depends_on:
      relay:
        condition: service_started
      migrate:
        condition: service_completed_successfully

  virtual-patient:
    <<: *myoreach
    command: ["virtual-patient", "--path", "circle", "--wait-for-trial"]
    environment:
      <<: *env
      MYOREACH_STATION_TOKEN: ${MYOREACH_SENSOR_CREDENTIAL:?run myoreach station-credentials into .env}
    cap_add: [SYS_NICE]
    depends_on: [relay]

  recorder:
    <<: *myoreach
    command: ["recorder-process"]
    environment:
      <<: *env
      MYOREACH_STATION_TOKEN: ${MYOREACH_RECORDER_CREDENTIAL:?run myoreach station-credentials into .env}
    depends_on:
      relay:
        condition: service_started
      migrate:
        condition: service_completed_successfully

  api:
    <<: *myoreach
    command: ["api"]
    environment:
      <<: *env
      MYOREACH_API_HOST: 0.0.0.0
      MYOREACH_STATION_TOKEN: ${MYOREACH_API_CREDENTIAL:?run myoreach station-credentials into .env}
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully

  dashboard:
    <<: *myoreach
    command: ["dashboard", "serve"]
    environment:
      <<: *env
      MYOREACH_DASHBOARD_HOST: 0.0.0.0
      MYOREACH_STATION_TOKEN: ${MYOREACH_DASHBOARD_CREDENTIAL:?run myoreach station-credentials into .env}
    ports:
      - "127.0.0.1:8090:8090"
      - "127.0.0.1:8091:8091"
    depends_on:
      migrate:
        condition: service_completed_successfully

volumes:
  myoreach-data:
